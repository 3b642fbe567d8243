"""Running a scenario and writing its results: ``stewart-fmu run``."""

from __future__ import annotations

import dataclasses
import sys
from contextlib import nullcontext
from pathlib import Path

import pandas as pd

from stewart_fmu.background_import import BackgroundImport
from stewart_fmu.controllers import controller_for_fmu, delay_warnings
from stewart_fmu.cosim.components import describe_component
from stewart_fmu.cosim.engines import engine
from stewart_fmu.cosim.figure_workers import Call, FigureWorkers, make_calls
from stewart_fmu.cosim.master import StoppedRunError
from stewart_fmu.cosim.metrics import compute_metrics, has_tracking
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.overrides import apply_settings
from stewart_fmu.cosim.results_folder import REPORT_FILE, ResultsFolder, strict_json, write_json
from stewart_fmu.cosim.run_options import RunOptions
from stewart_fmu.cosim.ssp import Scenario, load_scenario, swap_fmus
from stewart_fmu.cosim.ssp_archive import load_scenario_archive
from stewart_fmu.names import CONTROLLER

RESULTS_FILE = "results.csv"
METRICS_FILE = "metrics.json"
FIGURES = "stewart_fmu.cosim.run_figures"
REPORT = "stewart_fmu.studies.report"
FIGURE_MODULES = (FIGURES, REPORT)
"""What a run's figures and report import (matplotlib, plotly): on a thread while the run runs, when it
has no :class:`~stewart_fmu.cosim.figure_workers.FigureWorkers` to draw them."""
TRACKING_WORKER, FORCES_WORKER = 0, 1
"""The run's figure workers: the first draws the tracking, error and path figures, the second the forces
and writes the report (about as long; the second starts later, forked from the first: docs/benchmarks.md)."""
WORKER_WARM_UPS = ((f"{FIGURES}:warm_up",), (f"{REPORT}:warm_up",))
"""What each of them readies while the run runs (the second starts with what the first readied)."""
HANDED_OVER_ROWS = 50_000
"""The most rows whose figures go to the workers (500 s of 0.01 s steps, about 35 MB of results):
a hand-over copies the table through a pipe, three times for a run; a longer run's figures are
made in the command's own process."""


def figure_workers() -> FigureWorkers:
    """A run's two figure workers (:func:`run_scenario_folder` starts them before the run)."""
    return FigureWorkers(*WORKER_WARM_UPS)


def write_run(
    frame: pd.DataFrame,
    out: Path,
    title: str,
    label: str,
    failure: dict[str, object] | None = None,
    warnings: list[str] | None = None,
    bounds: tuple[float, float] | None = None,
    figures: bool = True,
    workers: FigureWorkers | None = None,
) -> dict:
    """Write one run's ``metrics.json`` (with the failure and the warnings, if any) and its PNG plots into ``out``.

    ``figures = False`` writes the metrics alone (a study that keeps many runs). With
    ``workers`` (:func:`figure_workers`) the plots are drawn there and may still be drawing
    when this returns: leaving the workers' block waits for them.
    """
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, object] = compute_metrics(frame) if len(frame) else {}
    if failure is not None:
        metrics["failure"] = failure
    if warnings:
        metrics["warnings"] = warnings
    write_json(out / METRICS_FILE, metrics)
    if not figures:
        return strict_json(metrics)
    tracking: list[Call] = []
    forces: list[Call] = []
    if len(frame) >= 2 and has_tracking(frame):  # a scenario of the plant alone has none of these
        runs = {label: frame}
        tracking = [
            (f"{FIGURES}:plot_tracking", (runs, out / "tracking.png", f"{title}: tracking per axis")),
            (f"{FIGURES}:plot_errors", (runs, out / "errors.png", f"{title}: tracking errors")),
            (f"{FIGURES}:plot_path_3d", (runs, out / "path_3d.png", f"{title}: path")),
        ]
    if len(frame) >= 2 and "max_abs_force_N" in metrics:
        forces.append((f"{FIGURES}:plot_forces", (frame, out / "forces.png", f"{title}: leg forces", bounds)))
    _make(workers, frame, TRACKING_WORKER, tracking)
    _make(workers, frame, FORCES_WORKER, forces)
    return strict_json(metrics)


def write_report(out: Path, frame: pd.DataFrame, metrics: dict, workers: FigureWorkers | None = None) -> Path:
    """Write the run's ``report.html`` into ``out`` (in ``workers``, as :func:`write_run`, when given); its path."""
    _make(workers, frame, FORCES_WORKER, [(f"{REPORT}:run_report", (out, frame, metrics))])
    return out / REPORT_FILE


def _make(workers: FigureWorkers | None, frame: pd.DataFrame, worker: int, calls: list[Call]) -> None:
    """Hand ``calls`` (about ``frame``) over to ``worker``; make them here where there are no workers or it is long."""
    if workers is None or len(frame) > HANDED_OVER_ROWS:
        make_calls(calls)
    else:
        workers.hand_over(worker, calls)


def load_any_scenario(path: Path) -> Scenario:
    """The scenario of a folder (its SystemStructure.ssd) or of an ``.ssp`` archive."""
    if Path(path).suffix == ".ssp" and Path(path).is_file():
        return load_scenario_archive(path)
    return load_scenario(path)


def run_scenario_folder(
    folder: Path, out: Path, options: RunOptions | None = None, workers: FigureWorkers | None = None
) -> tuple[pd.DataFrame, dict]:
    """Run the scenario in ``folder`` (or an ``.ssp`` archive) as ``options`` say and write its results into ``out``.

    The engine is one of :data:`~stewart_fmu.cosim.engines.ENGINES`, with its own step orders
    and whether it takes swapped FMUs. A run that fails or is interrupted still writes the rows
    it made, ``metrics.json`` with the failure and the plots, then raises
    (:class:`~stewart_fmu.cosim.master.StoppedRunError`). ``workers`` (:func:`figure_workers`,
    entered by the caller) are started here, once the scenario is checked, and draw the plots
    (:func:`write_run`).
    """
    options = options or RunOptions()
    runner = engine(options.engine)
    runner.check(options)
    scenario = load_any_scenario(folder)
    swap_fmus(scenario, options.fmus)
    if options.native:
        for note in use_native_twins(scenario, options.fmus):
            _warn(options, note)
    apply_settings(scenario, options.settings)
    label = controller_label(scenario)
    order = runner.step_order(scenario, options.algorithm)
    if workers is not None:
        workers.start()
    with ResultsFolder(out, RESULTS_FILE) as results:
        try:
            with nullcontext() if workers is not None and workers.running else BackgroundImport(*FIGURE_MODULES):
                frame = runner.run(scenario, order, options, results.stream)
        except StoppedRunError as stopped:
            results.finish(stopped.frame)
            write_run(
                stopped.frame,
                out,
                scenario.name,
                label,
                stopped.failure(),
                run_warnings(scenario, stopped.frame, options),
                force_bounds(scenario),
                workers=workers,
            )
            raise
        results.finish(frame)
        warnings = run_warnings(scenario, frame, options)
        bounds = force_bounds(scenario)
        metrics = write_run(frame, out, scenario.name, label, warnings=warnings, bounds=bounds, workers=workers)
    return frame, metrics


def run_warnings(scenario: Scenario, frame: pd.DataFrame, options: RunOptions) -> list[str]:
    """What made this run track worse than it could (a controller's fixed delay against the one its data show), told."""
    warnings = delay_warnings(frame, ((c.name, c.source.stem, c.parameters) for c in scenario.components))
    for message in warnings:
        _warn(options, message)
    return warnings


def _warn(options: RunOptions, message: str) -> None:
    """Tell ``options.warn``, else stderr."""
    if options.warn is not None:
        options.warn(message)
    else:
        print(f"warning: {message}", file=sys.stderr)


def force_bounds(scenario: Scenario) -> tuple[float, float] | None:
    """The controller's hard bounds on the leg forces (N) as the scenario sets them, or None where it has none.

    Read from its FMU's parameters: ``F_min`` and ``F_max`` (the NMPC), or ``F_limit`` when
    ``saturate`` is true (the PID), each the scenario's binding or the FMU's start value.
    """
    component = scenario.component(CONTROLLER)
    if component is None:
        return None
    variables = describe_component(scenario, dataclasses.replace(component, connectors=[]))

    def value(name: str) -> object:
        return component.parameters.get(name, variables[name].start)

    if "F_min" in variables and "F_max" in variables:
        return float(value("F_min")), float(value("F_max"))
    if "saturate" in variables and "F_limit" in variables and str(value("saturate")).lower() in ("true", "1"):
        return -float(value("F_limit")), float(value("F_limit"))
    return None


def controller_label(scenario: Scenario) -> str:
    """What the scenario's controller is called in plots: its row of the controller table, by FMU file."""
    component = scenario.component(CONTROLLER)
    kind = None if component is None else controller_for_fmu(component.source.stem)
    return scenario.name if kind is None else kind.label
