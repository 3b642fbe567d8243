"""One run of a sweep, as a Dask task: the master in the worker's process, the metrics back.

A run that fails (a leg leaves the stroke, an unreachable reference) returns a row with its
error and the metrics of what it computed; only a bug raises. Each attempt leaves a marker
file, so that a run retried after its worker died is counted.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any

from stewart_fmu.cosim.master import Master, StoppedRunError
from stewart_fmu.cosim.metrics import compute_metrics
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.results_folder import ResultsFolder, strict_json
from stewart_fmu.cosim.run import RESULTS_FILE, controller_label, force_bounds, write_run
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.errors import StewartError
from stewart_fmu.sweep.spec import Run

STATUS_COMPLETED, STATUS_FAILED, STATUS_ERROR = "completed", "failed", "error"
"""A run's status: it ran to its stop time; an FMU refused or a leg left the stroke; a bug (a traceback)."""


def run_row(run: Run) -> dict[str, Any]:
    """The first columns of a run's row: its id, its scenario and the values it binds."""
    return {"run_id": run.run_id, "scenario": Path(run.scenario).name, **dict(run.values)}


def run_one(
    run: Run, stop_time: float | None, attempts: str, keep: str | None = None, figures: bool = True
) -> dict[str, Any]:
    """Run ``run`` and return its row: the scenario, the values, every metric, status, error, wall time, worker.

    Parameters
    ----------
    run : Run
        The scenario and the values to bind.
    stop_time : float, optional
        End of the run (s).
    attempts : str
        Folder for the attempt markers.
    keep : str, optional
        Folder to keep the run's results in (``keep/<run id>/``); none kept when omitted.
    figures : bool
        Whether the kept results have the run's figures too.

    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    Path(attempts, f"{run.run_id}.{os.getpid()}.{time.time_ns()}").touch()
    start = time.perf_counter()
    row = run_row(run)
    frame, failure = None, None
    try:
        scenario = load_scenario(run.scenario)
        if run.native:
            use_native_twins(scenario)  # (a component without a twin keeps its FMU: the sweep's notes say so)
        for key, value in run.values:
            component, variable = key.split(".")
            scenario.component(component).bind(variable, value)
        try:
            frame = Master(scenario, progress=False).run(stop_time)
            row.update(status=STATUS_COMPLETED, error="")
        except StoppedRunError as stopped:
            frame, failure = stopped.frame, stopped.failure()
            row.update(status=STATUS_FAILED, error=str(stopped), failure_time_s=stopped.time)
        if keep is not None and frame is not None:
            out = Path(keep, run.run_id)
            with ResultsFolder(out, RESULTS_FILE) as results:
                results.finish(frame)
                write_run(
                    frame,
                    out,
                    scenario.name,
                    controller_label(scenario),
                    failure,
                    bounds=force_bounds(scenario),
                    figures=figures,
                )
    except StewartError as error:  # refused before any row (a binding, an FMU that will not load)
        row.update(status=STATUS_FAILED, error=str(error))
    if frame is not None and len(frame) >= 2:
        row.update(compute_metrics(frame))
    row["wall_time_s"] = time.perf_counter() - start
    row["worker"] = worker
    return strict_json(row)
