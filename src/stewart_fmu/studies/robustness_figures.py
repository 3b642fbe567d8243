"""The robustness study's figures: the RMS error per case and controller, and the push.

Kept apart from :mod:`stewart_fmu.studies.robustness_report` so that matplotlib is imported
only where a figure is drawn (the study imports this module while its runs run).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stewart_fmu.cosim.metrics import RECOVERY_BAND_M, TRACKING_COLUMNS, tracking_errors  # noqa: E402
from stewart_fmu.cosim.run import RESULTS_FILE  # noqa: E402
from stewart_fmu.cosim.run_figures import Margins, save_figure  # noqa: E402
from stewart_fmu.studies.robustness import PUSH_START_S, ROBUST_CONTROLLERS, split_name  # noqa: E402
from stewart_fmu.sweep.runner import KEPT  # noqa: E402
from stewart_fmu.sweep.task import STATUS_COMPLETED  # noqa: E402
from stewart_fmu.trajectories import TRAJECTORIES  # noqa: E402

ROBUSTNESS_MARGINS = Margins(left=1.45, right=0.2, top=1.05, bottom=1.6, gap=0.75, column_gap=0.26)
"""The study figure's: its case names slanted under each panel, the title and the legend above
(fixed: ``tight_layout`` would draw the figure twice)."""


def plot_robustness(table: pd.DataFrame, path: Path, rms: str) -> Path:
    """The RMS error after 1 s (``table``'s column ``rms``) per case and controller, one panel per trajectory.

    On a log scale; a failed run's bar is hatched.
    """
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
        frame = pd.read_csv(results, usecols=["time", *TRACKING_COLUMNS])  # (half the time of every column)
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
