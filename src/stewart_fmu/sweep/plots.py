"""Pictures of a sweep, chosen from its shape.

One varied grid parameter: each metric against it, a line per base scenario (NMPC and PID on
one axis), failed runs marked. Two: a heat map of the tracking error per scenario. Random
draws: histograms and box plots of the metrics per scenario.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stewart_fmu.cosim.run_figures import save_figure  # noqa: E402
from stewart_fmu.sweep.spec import Sweep  # noqa: E402
from stewart_fmu.sweep.task import STATUS_COMPLETED

_METRICS = (
    ("rms_position_error_after_1s_m", "RMS position error after 1 s (mm)", 1e3, True),
    ("max_abs_force_N", "max |F| (N)", 1.0, False),
    ("step_time_median_s", "controller step, median (ms)", 1e3, False),
)


def _present(frame: pd.DataFrame) -> list[tuple[str, str, float, bool]]:
    return [m for m in _METRICS if m[0] in frame and frame[m[0]].notna().any()]


def _against_one(frame: pd.DataFrame, parameter: str, path: Path, title: str) -> Path:
    metrics = _present(frame)
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 3.2 * len(metrics)), sharex=True, squeeze=False)
    # One colour per controller (NMPC and PID told apart at a glance), one line style per trajectory.
    trajectories = list(dict.fromkeys(name.rsplit("_", 1)[0] for name in frame["scenario"]))
    styles = {t: ("-", "--", "-.", ":")[i % 4] for i, t in enumerate(trajectories)}
    colours = {"nmpc": "tab:blue", "pid": "tab:orange"}
    for ax, (column, label, scale, log) in zip(axes[:, 0], metrics, strict=True):
        for scenario, runs in frame.groupby("scenario", sort=False):
            runs = runs.sort_values(parameter)
            ok = runs[runs["status"] == STATUS_COMPLETED]
            trajectory, controller = (scenario.rsplit("_", 1) + [""])[:2]
            colour = colours.get(controller, "tab:grey")
            style = styles[trajectory]
            ax.plot(ok[parameter], scale * ok[column], style, color=colour, marker="o", ms=4, label=scenario)
            for value in runs.loc[runs["status"] != STATUS_COMPLETED, parameter]:
                ax.axvline(value, color=colour, lw=2.5, alpha=0.25)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8, ncol=2)
    axes[-1, 0].set_xlabel(f"{parameter}   (a pale vertical band: a failed run)")
    return save_figure(fig, path, title)


def _heat_maps(frame: pd.DataFrame, first: str, second: str, path: Path, title: str) -> Path:
    scenarios = list(dict.fromkeys(frame["scenario"]))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 4), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        runs = frame[frame["scenario"] == scenario]
        table = runs.pivot_table(index=second, columns=first, values="rms_position_error_after_1s_m") * 1e3
        image = ax.imshow(np.log10(table.to_numpy()), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(table.columns)), [f"{v:.4g}" for v in table.columns], rotation=45)
        ax.set_yticks(range(len(table.index)), [f"{v:.4g}" for v in table.index])
        ax.set_xlabel(first)
        ax.set_ylabel(second)
        ax.set_title(scenario)
        fig.colorbar(image, ax=ax, label="log10 RMS error after 1 s (mm)")
    return save_figure(fig, path, title)


def _distributions(frame: pd.DataFrame, path: Path, title: str) -> Path:
    metrics = _present(frame)
    ok = frame[frame["status"] == STATUS_COMPLETED]
    scenarios = list(dict.fromkeys(frame["scenario"]))
    fig, axes = plt.subplots(len(metrics), 2, figsize=(11, 3.2 * len(metrics)), squeeze=False)
    for row, (column, label, scale, log) in enumerate(metrics):
        data = [scale * ok.loc[ok["scenario"] == s, column].dropna().to_numpy() for s in scenarios]
        for values, scenario in zip(data, scenarios, strict=True):
            if len(values):
                bins = np.geomspace(values.min(), values.max(), 30) if log and values.min() > 0 else 30
                axes[row, 0].hist(values, bins=bins, alpha=0.6, label=scenario)
        axes[row, 0].set_xlabel(label)
        axes[row, 0].set_ylabel("runs")
        if log:
            axes[row, 0].set_xscale("log")
        axes[row, 1].boxplot(data, tick_labels=scenarios)
        axes[row, 1].set_ylabel(label)
        if log:
            axes[row, 1].set_yscale("log")
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    failed = int((frame["status"] != STATUS_COMPLETED).sum())
    return save_figure(fig, path, f"{title} ({len(ok)} runs, {failed} failed)")


def plot_sweep(sweep: Sweep, frame: pd.DataFrame, out: Path) -> list[Path]:
    """The sweep's figures in ``out`` (none when no run has metrics, or the sweep varies nothing)."""
    if not len(frame) or "rms_position_error_after_1s_m" not in frame or not sweep.parameters:
        return []
    title = sweep.path.stem
    if sweep.random:
        return [_distributions(frame, out / "distributions.png", f"{title}: Monte Carlo")]
    grid = list(sweep.grid)
    if len(grid) == 1:
        return [_against_one(frame, grid[0], out / f"against_{grid[0].replace('.', '_')}.png", title)]
    if len(grid) == 2:
        return [_heat_maps(frame, grid[0], grid[1], out / "heat_map.png", title)]
    return [_distributions(frame, out / "distributions.png", title)]
