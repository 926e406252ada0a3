"""Co-simulation master, scenarios, metrics, reports and the heartlander command line."""
