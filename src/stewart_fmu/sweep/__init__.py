"""Parameter sweeps and Monte Carlo studies over scenarios, run as Dask tasks (``stewart-fmu sweep``)."""
