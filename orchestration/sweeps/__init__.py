"""Monte Carlo sweeps: the spec (spec), the distributions (distributions), the check against the
FMUs (prepare), the run table (table), the runs on Dask (runner), the report (report); the
shipped specs are this folder's TOML files."""
