"""A run's figures (tracking, path, errors, forces), written as PNG files with no screen needed."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: works on machines without a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stewart_fmu.cosim.metrics import step_times, tracking_errors  # noqa: E402
from stewart_fmu.files import atomic_path
from stewart_fmu.names import FORCE_NAMES

_AXES_CM = (("x", "x (cm)", 0.0), ("y", "y (cm)", 0.0), ("z", "z - 50 (cm)", 0.5))


@dataclass(frozen=True)
class Margins:
    """Margins round a figure's axes (inches), the gaps between stacked and side-by-side axes (fractions of theirs).

    Every run draws the same four figures, whose text (labels, tick numbers) has the same room
    each time: fixed margins lay them out without ``tight_layout``, which measures every text by
    drawing the figure once more (as long again as the drawing that writes the file).
    """

    left: float = 1.05
    right: float = 0.25
    top: float = 0.6
    bottom: float = 0.55
    gap: float = 0.12
    column_gap: float = 0.2

    def apply(self, fig: plt.Figure) -> None:
        """Place ``fig``'s axes within these margins."""
        width, height = fig.get_size_inches()
        fig.subplots_adjust(
            left=self.left / width,
            right=1 - self.right / width,
            top=1 - self.top / height,
            bottom=self.bottom / height,
            hspace=self.gap,
            wspace=self.column_gap,
        )


RUN_MARGINS = Margins()
"""The run figures' margins: room for a y label and tick labels such as 6x10^-1 (a log axis), the title on top."""


def save_figure(fig: plt.Figure, path: Path, title: str, dpi: float = 120, margins: Margins | None = None) -> Path:
    """Give ``fig`` its title, lay it out (within ``margins``, else to fit its text), write ``path`` (PNG), close it."""
    fig.suptitle(title)
    if margins is None:
        fig.tight_layout()
    else:
        margins.apply(fig)
    with atomic_path(path) as temporary:
        fig.savefig(temporary, dpi=dpi)
    plt.close(fig)
    return path


def warm_up() -> None:
    """Draw a small throwaway figure (a log axis, text, a legend) into memory (a figure worker's start).

    A process's first figure loads the fonts and builds the math-text parser that a log axis's
    tick labels need, which the figures after it find made; done in a figure worker while the
    run runs, the first real figure does not wait for them.
    """
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.semilogy([0.0, 1.0], [1e-3, 1.0], label="warm-up")
    ax.set_title("warm-up")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png", dpi=40)
    plt.close(fig)


def plot_tracking(runs: dict[str, pd.DataFrame], path: Path, title: str, until: float | None = None) -> Path:
    """Platform position per axis (cm) against the reference, for one or several runs.

    ``runs`` maps a label (``"NMPC"``, ``"PID"``) to a results table; the reference is taken
    from the first. ``until`` (s) cuts the time axis (the paper's zoom on the first 0.5 s).
    """
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    first = next(iter(runs.values()))
    keep = slice(None) if until is None else first["time"] <= until + 1e-9
    time = first["time"][keep]
    for ax, (name, label, offset) in zip(axes, _AXES_CM, strict=True):
        ax.plot(time, 100 * (first[f"trajectory.{name}_ref"][keep] - offset), "k--", lw=1.5, label="reference")
        for run_label, frame in runs.items():
            ax.plot(time, 100 * (frame[f"platform.{name}"][keep] - offset), lw=1.2, label=run_label)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=9)
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path, title, margins=RUN_MARGINS)


def plot_path_3d(runs: dict[str, pd.DataFrame], path: Path, title: str) -> Path:
    """3-D path of the platform (cm) and the reference."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(runs.values()))
    ax.plot(*(100 * (first[f"trajectory.{n}_ref"] - o) for n, _, o in _AXES_CM), "k--", lw=1.2, label="reference")
    for run_label, frame in runs.items():
        ax.plot(*(100 * (frame[f"platform.{n}"] - o) for n, _, o in _AXES_CM), lw=1.0, label=run_label)
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z - 50 (cm)")
    ax.legend()
    return save_figure(fig, path, title, margins=Margins(left=0.2, right=0.4, top=0.5, bottom=0.2))


def plot_errors(runs: dict[str, pd.DataFrame], path: Path, title: str) -> Path:
    """Position error (mm, log scale) and orientation error (mrad, as in the metrics) against time."""
    fig, (ax_pos, ax_ang) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for run_label, frame in runs.items():
        position, orientation = tracking_errors(frame)
        ax_pos.semilogy(frame["time"], 1e3 * np.maximum(position, 1e-9), lw=1.0, label=run_label)
        ax_ang.plot(frame["time"], 1e3 * orientation, lw=1.0, label=run_label)
    ax_pos.set_ylabel("position error (mm)")
    ax_ang.set_ylabel("orientation error (mrad)")
    ax_ang.set_xlabel("time (s)")
    for ax in (ax_pos, ax_ang):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=9)
    return save_figure(fig, path, title, margins=RUN_MARGINS)


def plot_forces(frame: pd.DataFrame, path: Path, title: str, bounds: tuple[float, float] | None = None) -> Path:
    """Leg forces (N) applied to the plant with the controller's bounds, and its time per step (ms, log scale).

    The time axis is logarithmic: a first step that converges from cold takes a hundred
    ordinary ones, and would flatten them on a linear axis.
    """
    timed = step_times(frame)
    fig, axes = plt.subplots(2 if timed else 1, 1, figsize=(9, 7 if timed else 4.5), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for name in FORCE_NAMES:
        ax.plot(frame["time"], frame[f"platform.{name}"], lw=1.0, label=name)
    if bounds is not None:
        for index, bound in enumerate(bounds):
            label = f"bounds {bounds[0]:g}, {bounds[1]:g} N" if index == 0 else None
            ax.axhline(bound, color="black", ls="--", lw=0.8, label=label)
    ax.set_ylabel("leg force (N)")
    ax.legend(ncol=7, fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    if timed:
        ax_time = axes[1, 0]
        if timed.preparation is not None:
            whole = 1e3 * (timed.feedback + timed.preparation)
            ax_time.plot(timed.times, whole, lw=0.8, color="tab:orange", label="feedback + preparation")
        label = f"feedback ({timed.kind.feedback_time})"
        ax_time.plot(timed.times, 1e3 * timed.feedback, lw=0.8, color="tab:gray", label=label)
        ax_time.set_yscale("log")
        ax_time.set_ylabel(f"{timed.kind.label} time per step (ms, log)")
        ax_time.legend(fontsize=8, loc="upper right")
        ax_time.grid(alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("time (s)")
    return save_figure(fig, path, title, margins=RUN_MARGINS)
