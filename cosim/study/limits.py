"""The study's limits, apart from the engine so that the command line's parser reads them
without importing the engine (cosim.cli.study_args)."""

MAX_CASES = 1_000_000  # a case is a whole run (about a second): more is days of a cluster, or a typo
DEFAULT_CASE_TIMEOUT = 1800.0  # s of wall time per case: far beyond a real case, and a hang ends
