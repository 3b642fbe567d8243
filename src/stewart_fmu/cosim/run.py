"""Running a scenario and writing its results: ``stewart-fmu run``."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from stewart_fmu.controllers import controller_for_fmu, step_order_warnings
from stewart_fmu.cosim.ecos_engine import run_ecos
from stewart_fmu.cosim.libcosim_engine import run_libcosim
from stewart_fmu.cosim.master import ENGINES, Master, StoppedRunError
from stewart_fmu.cosim.metrics import compute_metrics, has_tracking
from stewart_fmu.cosim.results_folder import ResultsFolder, strict_json, write_json
from stewart_fmu.cosim.run_figures import plot_errors, plot_forces, plot_path_3d, plot_tracking
from stewart_fmu.cosim.ssp import Scenario, ScenarioError, load_scenario, swap_fmus
from stewart_fmu.names import CONTROLLER

RESULTS_FILE = "results.csv"
METRICS_FILE = "metrics.json"


def write_run(
    frame: pd.DataFrame,
    out: Path,
    title: str,
    label: str,
    failure: dict[str, object] | None = None,
    warnings: list[str] | None = None,
) -> dict:
    """Write ``metrics.json`` (with the failure and the warnings, if any) and the PNG plots of one run into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, object] = compute_metrics(frame) if len(frame) else {}
    if failure is not None:
        metrics["failure"] = failure
    if warnings:
        metrics["warnings"] = warnings
    write_json(out / METRICS_FILE, metrics)
    if len(frame) >= 2 and has_tracking(frame):  # a scenario of the plant alone has none of these
        runs = {label: frame}
        plot_tracking(runs, out / "tracking.png", f"{title}: tracking per axis")
        plot_path_3d(runs, out / "path_3d.png", f"{title}: path")
        plot_errors(runs, out / "errors.png", f"{title}: tracking errors")
    if len(frame) >= 2 and "max_abs_force_N" in metrics:
        plot_forces(frame, out / "forces.png", f"{title}: leg forces")
    return strict_json(metrics)


def run_scenario_folder(
    folder: Path,
    out: Path,
    stop_time: float | None = None,
    algorithm: str | None = None,
    progress: bool = True,
    warn: Callable[[str], None] | None = None,
    engine: str = "master",
    fmus: dict[str, Path] | None = None,
) -> tuple[pd.DataFrame, dict]:
    """Run the scenario in ``folder`` and write its results into ``out``.

    ``engine`` is ``"master"`` (the project's, ``algorithm`` gauss-seidel by default or jacobi)
    or ``"libcosim"``, ``"ecos"`` or ``"omsimulator"`` (which step in Jacobi order only). A run
    that fails or is interrupted still writes the rows it made, ``metrics.json`` with the failure and the plots, then
    raises (:class:`~stewart_fmu.cosim.master.StoppedRunError`). ``fmus`` swaps components' FMUs
    (component name -> FMU file) without editing the SSD (not in libcosim or ecos, which read it).
    """
    if Path(folder).suffix == ".ssp" and Path(folder).is_file():
        from stewart_fmu.cosim.ssp_archive import load_scenario_archive

        scenario = load_scenario_archive(folder)
    else:
        scenario = load_scenario(folder)
    if fmus:
        if engine in ("libcosim", "ecos"):
            raise ScenarioError(f"--fmu: {engine} reads the FMUs the SSD names; swap them with the master engine")
        swap_fmus(scenario, fmus)
    if engine not in ENGINES:
        raise ScenarioError(f"engine = {engine!r} is unknown; allowed: {', '.join(ENGINES)}")
    if engine != "master" and algorithm not in (None, "jacobi"):
        raise ScenarioError(f"--algorithm {algorithm}: {engine} steps in Jacobi order only")
    label = controller_label(scenario)
    order = "jacobi" if engine != "master" else scenario.step_order(algorithm)
    warnings = scenario_warnings(scenario, order)
    for message in warnings:
        if warn is not None:
            warn(message)
        else:
            print(f"warning: {message}", file=sys.stderr)
    with ResultsFolder(out, RESULTS_FILE) as results:
        try:
            if engine == "libcosim":
                frame = run_libcosim(scenario, stop_time, progress)
            elif engine == "ecos":
                frame = run_ecos(scenario, stop_time, progress)
            elif engine == "omsimulator":
                from stewart_fmu.cosim.omsimulator_engine import run_omsimulator

                frame = run_omsimulator(scenario, stop_time)
            else:
                master = Master(scenario, order, progress, warn)
                frame = master.run(stop_time, sink=results.stream)
        except StoppedRunError as stopped:
            results.finish(stopped.frame)
            write_run(stopped.frame, out, scenario.name, label, stopped.failure(), warnings)
            raise
        results.finish(frame)
        metrics = write_run(frame, out, scenario.name, label, warnings=warnings)
    return frame, metrics


def scenario_warnings(scenario: Scenario, algorithm: str) -> list[str]:
    """What will make this run track worse than it could (a controller's delay setting against the step order)."""
    return step_order_warnings(((c.name, c.source.stem, c.parameters) for c in scenario.components), algorithm)


def controller_label(scenario: Scenario) -> str:
    """What the scenario's controller is called in plots: its row of the controller table, by FMU file."""
    component = scenario.component(CONTROLLER)
    kind = None if component is None else controller_for_fmu(component.source.stem)
    return scenario.name if kind is None else kind.label
