"""Co-simulation master, scenarios, sweeps and the ``pneumo`` command line."""
