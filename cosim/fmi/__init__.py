"""FMUs as slaves of the master: loading, calling, isolating, packaging."""
