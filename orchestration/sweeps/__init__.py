"""Monte Carlo sweeps: the spec and its draws (spec), the runs on Dask (runner), the
report (report); the shipped specs are this folder's TOML files."""
