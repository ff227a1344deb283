"""The `cosim` command line: argument parsing and the commands."""
