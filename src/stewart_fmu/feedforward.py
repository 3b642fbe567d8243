"""Leg forces that make the model follow a reference exactly (inverse dynamics along it)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, WRENCH_NAMES
from stewart_fmu.trajectories import Trajectory


def feedforward_forces(model: StewartPlatformModel, trajectory: Trajectory, times: np.ndarray) -> pd.DataFrame:
    """Forces ``F(t)`` (N) from the inverse dynamics along ``trajectory`` at ``times`` (s).

    Every reference pose must be reachable (its legs inside the stroke), else
    :class:`~stewart_fmu.errors.StrokeError` names the leg.

    Returns
    -------
    pandas.DataFrame
        Columns ``time`` (s) and ``F1``..``F6`` (N).

    """
    poses, rates, accelerations = trajectory.evaluate(times)
    forces = np.empty((len(times), 6))
    for k, (q, qd, qdd) in enumerate(zip(poses, rates, accelerations, strict=True)):
        model.leg_lengths(q)  # raises StrokeError for an unreachable reference pose
        forces[k] = model.inverse_dynamics(q, qd, qdd)
    return pd.DataFrame({"time": times, **dict(zip(FORCE_NAMES, forces.T, strict=True))})


def hold_forces(model: StewartPlatformModel, pose: np.ndarray, times: np.ndarray, amplitude: float) -> pd.DataFrame:
    """Static holding forces at ``pose`` plus a small sine on each leg (N), for open-loop plant runs.

    Leg ``i`` gets ``amplitude sin(2 pi t + i)``: a gentle excitation of every mode that keeps the
    open-loop (unstable) platform inside the stroke for a few seconds. The external wrench columns
    are zero: the table has every input of the plant, so a host that reads it by name misses none.
    """
    static = model.static_forces(pose)
    forces = static[None, :] + amplitude * np.sin(2 * np.pi * times[:, None] + np.arange(6)[None, :])
    wrench = dict.fromkeys(WRENCH_NAMES, np.zeros(len(times)))
    return pd.DataFrame({"time": times, **dict(zip(FORCE_NAMES, forces.T, strict=True)), **wrench})
