"""Figures of single studies, written as PNG files: a plant run of another tool, leg forces, a Bode plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: works on machines without a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stewart_fmu.cosim.run_figures import save_figure  # noqa: E402
from stewart_fmu.errors import ResultsError  # noqa: E402
from stewart_fmu.model.platform import HOME_POSE  # noqa: E402
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES  # noqa: E402


def _columns(frame: pd.DataFrame, names: tuple[str, ...]) -> list[str]:
    """The columns of ``frame`` called ``name`` or ``<component>.name``, in ``names`` order."""
    found = []
    for name in names:
        matches = [c for c in frame.columns if c == name or c.endswith(f".{name}")]
        if not matches:
            raise ResultsError(f"column {name!r} not found in the results; columns are {list(frame.columns)}")
        found.append(matches[0])
    return found


def plot_leg_forces(frame: pd.DataFrame, path: Path, title: str) -> Path:
    """Six leg forces (N) against time (s), one panel each (the paper's Fig. 4)."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for ax, column, name in zip(axes.T.ravel(), _columns(frame, FORCE_NAMES), FORCE_NAMES, strict=True):
        ax.plot(frame["time"], frame[column], color="tab:blue", lw=1.2)
        ax.set_ylabel(f"{name} (N)")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return save_figure(fig, path, title)


def plot_plant_run(frame: pd.DataFrame, path: Path, title: str) -> Path:
    """Pose, leg lengths and input forces of a plant run against time."""
    fig, (ax_pos, ax_ang, ax_leg, ax_force) = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    pose = _columns(frame, POSE_NAMES)
    # Displacement from home: on one axis with z = 0.5 m, centimetres of x and y would not show.
    for column, name, home in zip(pose[:3], POSE_NAMES[:3], HOME_POSE[:3], strict=True):
        ax_pos.plot(frame["time"], frame[column] - home, label=f"{name} - {home:g}" if home else name)
    ax_pos.set_ylabel("position about home (m)")
    for column, name in zip(pose[3:], POSE_NAMES[3:], strict=True):
        ax_ang.plot(frame["time"], frame[column], label=name)
    ax_ang.set_ylabel("angle (rad)")
    for column, name in zip(_columns(frame, LEG_NAMES), LEG_NAMES, strict=True):
        ax_leg.plot(frame["time"], frame[column], label=name)
    ax_leg.set_ylabel("leg length (m)")
    force_columns = [c for c in frame.columns if c.split(".")[-1] in FORCE_NAMES]
    for column in force_columns:
        ax_force.plot(frame["time"], frame[column], label=column.split(".")[-1])
    ax_force.set_ylabel("force (N)")
    ax_force.set_xlabel("time (s)")
    for ax in (ax_pos, ax_ang, ax_leg, ax_force):
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(ncol=6, fontsize=8, loc="upper left")
    return save_figure(fig, path, title)


def plot_bode(model: object, path: Path, title: str) -> Path:
    """Bode magnitude from each leg force to each pose coordinate of a :class:`LinearModel`."""
    omega = np.logspace(-2, 3, 400)
    response = np.abs(model.frequency_response(omega))  # (frequencies, 6 pose, 6 forces)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    units = ("m/N", "m/N", "m/N", "rad/N", "rad/N", "rad/N")
    # Legs placed symmetrically give equal curves: styles and widths that differ keep each visible.
    styles = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 2)))
    for k, ax in enumerate(axes.ravel()):
        for j, force in enumerate(FORCE_NAMES):
            ax.loglog(omega, response[:, k, j], ls=styles[j], lw=2.2 - 0.3 * j, label=force)
        ax.set_title(f"{POSE_NAMES[k]} / F", fontsize=10)
        spread = response[:, k, :].max(axis=1) / np.maximum(response[:, k, :].min(axis=1), 1e-300)
        if spread.max() < 1.01:  # (said, since six curves on one line look like one)
            ax.text(0.03, 0.05, "F1 .. F6 coincide here", transform=ax.transAxes, fontsize=8)
        ax.set_ylabel(f"|G| ({units[k]})")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("frequency (rad/s)")
    axes[0, 0].legend(fontsize=7, ncol=2)
    return save_figure(fig, path, title)
