"""Orchestration by layer: cosim (FMI, masters, hosts), runs (scenarios and their runs),
analysis (metrics and reports) and sweeps; cli.py is the heartlander command, build.py
builds the FMUs."""
