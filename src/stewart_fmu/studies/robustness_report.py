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

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stewart_fmu.cosim.metrics import RECOVERY_BAND_M, tracking_errors  # noqa: E402
from stewart_fmu.cosim.run import RESULTS_FILE
from stewart_fmu.cosim.run_figures import Margins, save_figure  # noqa: E402
from stewart_fmu.cosim.ssp import ScenarioError, load_scenario
from stewart_fmu.files import write_text_atomically
from stewart_fmu.studies.robustness import (  # noqa: E402
    CASES,
    FOLDER,
    PUSH_START_S,
    ROBUST_CONTROLLERS,
    robust_run_cost,
    robustness_names,
    split_name,
)
from stewart_fmu.studies.tables import markdown_table  # noqa: E402
from stewart_fmu.sweep.runner import KEPT, run_sweep  # noqa: E402
from stewart_fmu.sweep.spec import Sweep, SweepError, sweep_runs  # noqa: E402
from stewart_fmu.sweep.task import STATUS_COMPLETED
from stewart_fmu.trajectories import TRAJECTORIES  # noqa: E402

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


def robustness_sweep(
    scenarios: Path,
    stop_time: float | None = None,
    trajectories: list[str] | None = None,
    cases: list[str] | None = None,
) -> Sweep:
    """The robustness scenarios in ``scenarios/robustness/`` (some trajectories and cases only) as one sweep."""
    for given, allowed, what in ((trajectories, TRAJECTORIES, "trajectory"), (cases, CASES, "case")):
        unknown = sorted(set(given or ()) - set(allowed))
        if unknown:
            raise SweepError(f"--{what} {unknown[0]}: unknown; allowed: {', '.join(allowed)}")
    folder = scenarios / FOLDER
    chosen = []
    for name in robustness_names():
        trajectory, case, _ = split_name(name)
        if (trajectories and trajectory not in trajectories) or (cases and case not in cases):
            continue
        if not (folder / name / "SystemStructure.ssd").is_file():
            raise SweepError(f"{folder / name}: not found; write the scenarios with `stewart-fmu write-scenarios`")
        chosen.append(str((folder / name).resolve()))
    for scenario in chosen:  # a stop time that is no whole number of steps: said once, before any run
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


ROBUSTNESS_MARGINS = Margins(left=1.45, right=0.2, top=1.05, bottom=1.6, gap=0.75, column_gap=0.26)
"""The study figure's: its case names slanted under each panel, the title and the legend above
(fixed: ``tight_layout`` would draw the figure twice)."""


def plot_robustness(table: pd.DataFrame, path: Path) -> Path:
    """The RMS error after 1 s per case and controller, one panel per trajectory (log scale; hatched: failed)."""
    rms = _COLUMNS[0][1]
    trajectories = list(dict.fromkeys(table["trajectory"]))
    cases = list(dict.fromkeys(table["case"]))
    controllers = list(dict.fromkeys(table["controller"]))
    colours = {c: plt.get_cmap("tab10")(i) for i, c in enumerate(controllers)}
    columns = min(2, len(trajectories))
    rows = -(-len(trajectories) // columns)
    # (at least 11 in wide: the title is one line)
    fig, axes = plt.subplots(rows, columns, figsize=(max(7 * columns, 11), 4.4 * rows), squeeze=False)
    width = 0.8 / len(controllers)
    for ax, trajectory in zip(axes.flat, trajectories, strict=False):
        part = table[table["trajectory"] == trajectory]
        early = []  # runs with no RMS after 1 s to draw (failed or ended before 1 s), said at the axis' foot
        for k, controller in enumerate(controllers):
            of = part[part["controller"] == controller].set_index("case")
            for i, case in enumerate(cases):
                if case not in of.index:
                    continue
                failed = of.loc[case, "run"] != STATUS_COMPLETED
                x = i + (k - (len(controllers) - 1) / 2) * width
                value = float(pd.to_numeric(of.loc[case, rms], errors="coerce"))  # (None: no such metric)
                if not np.isfinite(value):
                    early.append((x, controller, str(of.loc[case, "run"]) if failed else "under 1 s"))
                    continue
                ax.bar(x, value, width, color=colours[controller], hatch="//" if failed else None, edgecolor="white")
                if failed:
                    ax.annotate("failed", (x, value), ha="center", va="bottom", fontsize=7, rotation=90)
        ax.set_yscale("log")
        low, high = ax.get_ylim()
        ax.set_ylim(low, high * 6)  # room for the "failed" labels
        for x, controller, run in early:
            ax.annotate(run, (x, low), ha="center", va="bottom", fontsize=7, rotation=90, color=colours[controller])
        ax.set_xticks(np.arange(len(cases)), cases, rotation=25, ha="right", fontsize=8)
        ax.set_ylabel(rms)
        ax.set_title(TRAJECTORIES[trajectory].title if trajectory in TRAJECTORIES else trajectory)
        ax.axhline(0.1, color="grey", lw=0.8, ls="--")
        ax.grid(alpha=0.3, which="both", axis="y")
    for ax in list(axes.flat)[len(trajectories) :]:
        ax.set_visible(False)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[c]) for c in controllers]
    height = fig.get_size_inches()[1]
    fig.legend(handles, controllers, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.42 / height), ncol=len(controllers))
    title = "Off the nominal case: RMS position error after 1 s (hatched: the run failed; dashed: 0.1 mm)"
    return save_figure(fig, path, title, margins=ROBUSTNESS_MARGINS)


def plot_push(rows: pd.DataFrame, out: Path, path: Path) -> Path | None:
    """The position error from 0.5 s before to 2 s after the push, per trajectory and controller (kept results)."""
    pushed = rows[rows["scenario"].map(lambda name: split_name(name)[1] == "push")]
    if pushed.empty:
        return None
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for _, row in pushed.iterrows():
        results = out / KEPT / row["run_id"] / RESULTS_FILE
        if not results.is_file():
            continue
        frame = pd.read_csv(results)
        position, _ = tracking_errors(frame)
        window = (frame["time"] >= PUSH_START_S - 0.5) & (frame["time"] <= PUSH_START_S + 2.0)
        trajectory, _, controller = split_name(row["scenario"])
        style = {"nmpc": "-", "pid": "--"}.get(controller, ":")
        label = f"{trajectory}, {ROBUST_CONTROLLERS[controller].label}"
        ax.plot(frame["time"][window], 1e3 * position[window], style, label=label)
    ax.axvline(PUSH_START_S, color="grey", lw=0.8)
    ax.axhline(RECOVERY_BAND_M * 1e3, color="grey", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (mm)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    return save_figure(fig, path, f"A 5 N push along x at {PUSH_START_S:g} s (dotted: the recovery band)")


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
    rows = run_sweep(
        sweep, out, workers, None, resume, keep_results=True, progress=progress, say=say, run_figures=run_figures
    )
    table = robustness_table(rows)
    write_text_atomically(out / "robustness.csv", table.to_csv(index=False))
    write_text_atomically(out / "robustness.md", markdown_table(table))
    say(f"wrote {out / 'robustness.csv'} and {out / 'robustness.md'}")
    for figure in (plot_robustness(table, out / "robustness.png"), plot_push(rows, out, out / "robustness_push.png")):
        if figure is not None:
            say(f"wrote {figure}")
    return table
