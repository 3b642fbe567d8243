"""Co-simulation: the master algorithm on fmpy, scenarios, metrics and results."""
