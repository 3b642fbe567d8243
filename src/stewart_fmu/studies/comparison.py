"""``stewart-fmu compare``: the eight reference scenarios, NMPC against PID: table, figures and movies."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from stewart_fmu.controllers import CONTROLLERS
from stewart_fmu.cosim.figure_workers import FigureWorkers
from stewart_fmu.cosim.run import figure_workers, run_scenario_folder
from stewart_fmu.cosim.run_figures import plot_errors, plot_tracking
from stewart_fmu.cosim.run_options import RunOptions
from stewart_fmu.files import write_text_atomically
from stewart_fmu.studies.animation import animate_runs
from stewart_fmu.studies.report import comparison_report
from stewart_fmu.studies.tables import markdown_table
from stewart_fmu.trajectories import TRAJECTORIES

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


def compare(
    scenarios: Path,
    out: Path,
    options: RunOptions | None = None,
    movies: bool = True,
    say: Callable[[str], None] = print,
) -> pd.DataFrame:
    """Run all eight scenarios, write each one's results and the NMPC-against-PID table, figures and movies.

    Writes ``out/<scenario>/...`` (as :func:`run_scenario_folder`, with ``options``),
    ``out/comparison.md``, ``out/comparison.csv``, and per trajectory
    ``out/compare_<trajectory>.png`` (tracking per axis, NMPC against PID: the paper's Figs. 5,
    8, 10, 11) and ``out/compare_<trajectory>_first_0.5s.png`` (its Figs. 7, 9), and with
    ``movies`` ``out/compare_<trajectory>.mp4``, the platform moving under each controller side
    by side, each said with what it cost (to ``say``); ``out/report.html``, the interactive report.
    """
    options = options or RunOptions()
    metrics: dict[str, dict] = {}
    every_run: dict[str, dict[str, pd.DataFrame]] = {}
    with figure_workers() as workers:  # (started by the first run; each run's plots drawn there during the next)
        for trajectory in TRAJECTORIES:
            runs = every_run[trajectory] = _trajectory_runs(trajectory, scenarios, out, options, workers, metrics)
            _trajectory_figures(trajectory, runs, out, options.progress, movies, say)
    table = comparison_table(metrics)
    write_text_atomically(out / "comparison.csv", table.to_csv(index=False))
    write_text_atomically(out / "comparison.md", markdown_table(table))
    comparison_report(out, every_run, table)
    return table


def _trajectory_runs(
    trajectory: str, scenarios: Path, out: Path, options: RunOptions, workers: FigureWorkers, metrics: dict[str, dict]
) -> dict[str, pd.DataFrame]:
    """Run the trajectory's scenario with each controller, its metrics into ``metrics``; the results by controller."""
    runs = {}
    for controller in CONTROLLERS.values():
        name = f"{trajectory}_{controller.name}"
        runs[controller.label], metrics[name] = run_scenario_folder(scenarios / name, out / name, options, workers)
    return runs


def _trajectory_figures(
    trajectory: str, runs: dict[str, pd.DataFrame], out: Path, progress: bool, movies: bool, say: Callable[[str], None]
) -> None:
    """The trajectory's controllers compared: tracking (whole and first 0.5 s), errors and, with ``movies``, a movie."""
    title = TRAJECTORIES[trajectory].title
    plot_tracking(runs, out / f"compare_{trajectory}.png", f"Trajectory {title}: NMPC against PID")
    plot_tracking(runs, out / f"compare_{trajectory}_first_0.5s.png", f"Trajectory {title}: first 0.5 s", until=0.5)
    plot_errors(runs, out / f"compare_{trajectory}_errors.png", f"Trajectory {title}: tracking errors")
    if movies:  # (what each costs is said: they can be most of a comparison's time)
        start = time.perf_counter()
        path, frames = animate_runs(runs, out / f"compare_{trajectory}.mp4", progress, fps=15.0, trail=True)
        elapsed = time.perf_counter() - start
        rate = frames / max(elapsed, 1e-9)
        say(f"wrote {path}: {frames} frames in {elapsed:.0f} s ({rate:.0f} frames/s; --no-movies skips them)")
