"""Co-simulation through FMI: one FMU instance (fmi for FMI 2.0, fmi3 for FMI 3.0), the record of
a run (record), the fixed-step master loop on either (master; master3 runs the FMI 3.0 twins),
the system file (ssp) and the other hosts (hosts, native_hosts, container)."""
