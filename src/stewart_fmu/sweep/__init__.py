"""Parameter sweeps and Monte Carlo studies over scenarios, run as Dask tasks (``stewart-fmu sweep``)."""

SCHEDULER_TIMEOUT_S = 5.0
"""How long a sweep waits for a Dask scheduler to answer (``--scheduler-timeout``)."""
