"""Ways to advance a bound machine over a macro step, behind one protocol."""
