"""Running scenarios and writing their results: ``stewart-fmu run`` and ``stewart-fmu compare``."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from stewart_fmu.controllers import CONTROLLERS, controller_for_fmu, step_order_warnings
from stewart_fmu.cosim.ecos_engine import run_ecos
from stewart_fmu.cosim.libcosim_engine import run_libcosim
from stewart_fmu.cosim.master import ENGINES, Master, StoppedRunError
from stewart_fmu.cosim.metrics import SETTLING_BAND_M, compute_metrics, has_tracking
from stewart_fmu.cosim.results_folder import ResultsFolder, strict_json, write_json
from stewart_fmu.cosim.ssp import Scenario, ScenarioError, load_scenario, swap_fmus
from stewart_fmu.names import CONTROLLER
from stewart_fmu.plots import plot_errors, plot_forces, plot_path_3d, plot_tracking
from stewart_fmu.trajectories import TRAJECTORIES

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


_TABLE_METRICS = (
    ("rms_position_error_after_1s_m", "RMS position error after 1 s (mm)", 1e3),
    ("max_position_error_after_1s_m", "max position error after 1 s (mm)", 1e3),
    ("rms_orientation_error_rad", "RMS orientation error (mrad)", 1e3),
    ("max_abs_force_N", "max abs F (N)", 1.0),
    ("settling_time_s", "settling time (s)", 1.0),
    ("solve_time_median_s", "median feedback time (ms)", 1e3),
    ("solve_time_max_s", "max feedback time (ms)", 1e3),
    ("step_time_median_s", "median feedback + preparation (ms)", 1e3),
    ("step_time_max_s", "max feedback + preparation (ms)", 1e3),
)


def comparison_table(metrics: dict[str, dict]) -> pd.DataFrame:
    """One row per scenario (trajectory, controller), the metrics in display units."""
    rows = []
    for name, values in metrics.items():
        trajectory, controller = name.rsplit("_", 1)
        row = {"trajectory": trajectory, "controller": CONTROLLERS[controller].label}
        for key, label, scale in _TABLE_METRICS:
            value = values.get(key)
            row[label] = None if value is None else value * scale
        rows.append(row)
    return pd.DataFrame(rows)


def _cell(column: str, value: object) -> str:
    if isinstance(value, float) and not pd.isna(value):
        return f"{value:.3g}"
    if isinstance(value, str):
        return value
    return f"not within {SETTLING_BAND_M * 1e3:g} mm" if column.startswith("settling") else "-"


def markdown_table(table: pd.DataFrame) -> str:
    """A table as Markdown, numbers to three significant digits (a missing settling time says why)."""
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "|".join("---" for _ in table.columns) + "|"]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(_cell(column, value) for column, value in row.items()) + " |")
    return "\n".join(lines) + "\n"


def compare(
    scenarios: Path,
    out: Path,
    stop_time: float | None = None,
    algorithm: str | None = None,
    progress: bool = True,
    warn: Callable[[str], None] | None = None,
    movies: bool = True,
) -> pd.DataFrame:
    """Run all eight scenarios, write each one's results and the NMPC-against-PID table, figures and movies.

    Writes ``out/<scenario>/...`` (as :func:`run_scenario_folder`), ``out/comparison.md``,
    ``out/comparison.csv``, and per trajectory ``out/compare_<trajectory>.png`` (tracking per
    axis, NMPC against PID: the paper's Figs. 5, 8, 10, 11) and
    ``out/compare_<trajectory>_first_0.5s.png`` (its Figs. 7, 9), and with ``movies``
    ``out/compare_<trajectory>.mp4``, the platform moving under each controller side by side.
    """
    metrics: dict[str, dict] = {}
    for trajectory in TRAJECTORIES:
        runs = {}
        for controller in CONTROLLERS.values():
            name = f"{trajectory}_{controller.name}"
            frame, metrics[name] = run_scenario_folder(
                scenarios / name, out / name, stop_time, algorithm, progress, warn
            )
            runs[controller.label] = frame
        title = TRAJECTORIES[trajectory].title
        plot_tracking(runs, out / f"compare_{trajectory}.png", f"Trajectory {title}: NMPC against PID")
        plot_tracking(runs, out / f"compare_{trajectory}_first_0.5s.png", f"Trajectory {title}: first 0.5 s", until=0.5)
        plot_errors(runs, out / f"compare_{trajectory}_errors.png", f"Trajectory {title}: tracking errors")
        if movies:
            from stewart_fmu.animation import animate_runs

            animate_runs(runs, out / f"compare_{trajectory}.mp4", progress, fps=15.0, trail=True)
    table = comparison_table(metrics)
    table.to_csv(out / "comparison.csv", index=False)
    (out / "comparison.md").write_text(markdown_table(table))
    return table
