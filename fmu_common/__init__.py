"""Parameter declarations and the FMI slave base shared by the HeartLander FMUs."""
