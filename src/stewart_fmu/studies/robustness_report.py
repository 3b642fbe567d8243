"""``stewart-fmu robustness``: every robustness scenario run as one sweep, then its table and figures.

The runs go through the sweep runner (:mod:`stewart_fmu.sweep.runner`: Dask workers, a
progress bar, failed runs kept as rows, ``--resume``), their results kept (``results.csv`` and
``metrics.json``; ``--run-figures`` adds each run's figures). Then:

- ``robustness.csv`` and ``robustness.md``: one row per trajectory, case and controller,
  with the RMS and the largest position error after 1 s, the largest force, the steady error
  (the mean over the last 2 s), the recovery time after the push, the NMPC's median feedback
  time (the runs share the cores: ``make bench`` times it alone), the loop delay it found and
  how often that changed, and how the run ended;
- ``robustness.png``: the RMS error per case, NMPC against PID and the paper's NMPC, one panel
  per trajectory;
- ``robustness_push.png``: the position error around the push, per trajectory.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from stewart_fmu.background_import import BackgroundImport
from stewart_fmu.cosim.metrics import RECOVERY_BAND_M
from stewart_fmu.cosim.ssp import ScenarioError, load_scenario
from stewart_fmu.files import write_text_atomically
from stewart_fmu.studies.robustness import (
    CASES,
    FOLDER,
    ROBUST_CONTROLLERS,
    robust_run_cost,
    robustness_names,
    split_name,
)
from stewart_fmu.studies.tables import markdown_table
from stewart_fmu.sweep.runner import run_sweep
from stewart_fmu.sweep.spec import Sweep, SweepError, sweep_runs
from stewart_fmu.sweep.task import STATUS_COMPLETED
from stewart_fmu.trajectories import TRAJECTORIES

FIGURES_MODULE = "stewart_fmu.studies.robustness_figures"
"""The study's figures (matplotlib, most of a second to import: done while the runs run)."""

_COLUMNS = (
    ("rms_position_error_after_1s_m", "RMS error after 1 s (mm)", 1e3),
    ("max_position_error_after_1s_m", "max error after 1 s (mm)", 1e3),
    ("max_abs_force_N", "max |F| (N)", 1.0),
    ("mean_position_error_last_2s_m", "steady error, last 2 s (mm)", 1e3),
    ("recovery_time_s", f"recovery to {RECOVERY_BAND_M * 1e3:g} mm (s)", 1.0),
    ("solve_time_median_s", "NMPC feedback, median (ms)", 1e3),
    ("loop_delay_samples", "loop delay (samples)", 1),
    ("loop_delay_switches", "delay switches", 1),
)
RMS_COLUMN = _COLUMNS[0][1]
"""The table's column of the RMS error after 1 s (mm)."""


def robustness_sweep(
    scenarios: Path,
    stop_time: float | None = None,
    trajectories: list[str] | None = None,
    cases: list[str] | None = None,
    controllers: list[str] | None = None,
) -> Sweep:
    """The scenarios in ``scenarios/robustness/`` (all, or some trajectories, cases or controllers) as one sweep."""
    filters = (trajectories, cases, controllers)  # (in the order of a scenario's name)
    allowed_names = (TRAJECTORIES, CASES, ROBUST_CONTROLLERS)
    for given, allowed, what in zip(filters, allowed_names, ("trajectory", "case", "controller"), strict=True):
        unknown = sorted(set(given or ()) - set(allowed))
        if unknown:
            raise SweepError(f"--{what} {unknown[0]}: unknown; allowed: {', '.join(allowed)}")
    folder = scenarios / FOLDER
    chosen = []
    for name in robustness_names():
        if any(given and part not in given for part, given in zip(split_name(name), filters, strict=True)):
            continue
        if not (folder / name / "SystemStructure.ssd").is_file():
            raise SweepError(f"{folder / name}: not found; write the scenarios with `stewart-fmu write-scenarios`")
        chosen.append(str((folder / name).resolve()))
    if stop_time is not None:  # no whole number of steps: said once, before any run
        for scenario in chosen:
            try:
                load_scenario(scenario).steps_until(stop_time)
            except ScenarioError as error:
                raise SweepError(f"--stop-time {stop_time}: {error}") from None
    sweep = Sweep(folder, chosen, {}, {}, stop_time=stop_time, cost=robust_run_cost)
    sweep.runs = sweep_runs(sweep)
    return sweep


def robustness_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per run of the sweep: trajectory, case, controller, its metrics in display units and its end."""
    table = []
    for _, row in rows.iterrows():
        trajectory, case, controller = split_name(row["scenario"])
        entry = {
            "trajectory": trajectory,
            "case": CASES[case].title,
            "controller": ROBUST_CONTROLLERS[controller].label,
            "run": STATUS_COMPLETED
            if row["status"] == STATUS_COMPLETED
            else f"failed at {row.get('failure_time_s', float('nan')):.2f} s",
        }
        for key, label, scale in _COLUMNS:
            value = row.get(key)
            entry[label] = None if value is None or pd.isna(value) else float(value) * scale
        table.append(entry)
    return pd.DataFrame(table)


def run_robustness(
    sweep: Sweep,
    out: Path,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    say=print,
    run_figures: bool = False,
) -> pd.DataFrame:
    """Run the sweep (results kept), then write the table and the figures into ``out``; the table.

    Each run's own figures are kept too if ``run_figures`` (drawing them is a large share of a
    native study's time).
    """
    with BackgroundImport(FIGURES_MODULE):  # (the main process waits on the workers meanwhile)
        rows = run_sweep(
            sweep, out, workers, None, resume, keep_results=True, progress=progress, say=say, run_figures=run_figures
        )
    from stewart_fmu.studies.robustness_figures import plot_push, plot_robustness

    table = robustness_table(rows)
    write_text_atomically(out / "robustness.csv", table.to_csv(index=False))
    write_text_atomically(out / "robustness.md", markdown_table(table))
    say(f"wrote {out / 'robustness.csv'} and {out / 'robustness.md'}")
    for figure in (
        plot_robustness(table, out / "robustness.png", RMS_COLUMN),
        plot_push(rows, out, out / "robustness_push.png"),
    ):
        if figure is not None:
            say(f"wrote {figure}")
    return table
