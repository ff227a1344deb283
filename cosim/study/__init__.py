"""Studies of many runs: the study engine on Dask, the seed papers' studies, coupling studies."""
