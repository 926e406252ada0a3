"""Co-simulation through FMI: one FMU instance (fmi), the record of a run (record), the
fixed-step masters (master for FMI 2.0, master3 for the FMI 3.0 twins), the system file
(ssp), the other hosts (hosts, container) and the FMUs' native binary (shim)."""
