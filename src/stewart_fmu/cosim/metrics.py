"""Tracking metrics of a scenario run (docs/contract.md section 7), from its results table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stewart_fmu.controllers import ControllerKind, timed_controller
from stewart_fmu.names import CONTROLLER, DISTURBANCE, FORCE_NAMES, PLATFORM, POSE_NAMES, TRAJECTORY, WRENCH_NAMES

TRANSIENT_S = 1.0
"""Metrics "after 1 s" leave out the initial transient (s)."""
SETTLING_BAND_M = 0.002
"""The transient has settled once the position error stays below this band (m)."""
RECOVERY_BAND_M = 1e-4
"""A disturbance has been recovered from once the position error stays below this band (m)."""
STEADY_WINDOW_S = 2.0
"""The steady error is the mean position error over the run's last this many seconds."""


TRACKING_COLUMNS = [f"{PLATFORM}.{n}" for n in POSE_NAMES] + [f"{TRAJECTORY}.{n}_ref" for n in POSE_NAMES]
"""The results' columns the tracking errors are made of: the plant's pose, then the trajectory's reference."""


def has_tracking(frame: pd.DataFrame) -> bool:
    """Whether the results hold the plant's pose and the trajectory's reference (what tracking metrics need)."""
    return all(name in frame for name in TRACKING_COLUMNS)


def tracking_errors(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m, Euclidean) and orientation error (rad, norm of the angle errors) per row."""
    poses = frame[TRACKING_COLUMNS].to_numpy()
    error = poses[:, : len(POSE_NAMES)] - poses[:, len(POSE_NAMES) :]
    return np.linalg.norm(error[:, :3], axis=1), np.linalg.norm(error[:, 3:], axis=1)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2))) if values.size else math.nan


def settling_time(times: np.ndarray, error: np.ndarray, band: float = SETTLING_BAND_M) -> float | None:
    """First time (s) after which ``error`` stays within ``band``; None if it never does."""
    outside = np.flatnonzero(error > band)
    if outside.size == 0:
        return float(times[0])
    if outside[-1] == len(error) - 1:
        return None
    return float(times[outside[-1] + 1])


def recovery_time(times: np.ndarray, error: np.ndarray, onset: float, band: float = RECOVERY_BAND_M) -> float | None:
    """Time (s) from ``onset`` until ``error`` stays within ``band`` (0: never left it; None: ends outside)."""
    after = times >= onset - 1e-9
    outside = np.flatnonzero(after & (error > band))
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(error) - 1:
        return None
    return float(times[outside[-1] + 1] - onset)


def _disturbance_metrics(frame: pd.DataFrame, times: np.ndarray, position: np.ndarray) -> dict[str, float | None]:
    """When the recorded external wrench starts, and how long the error takes to come back within its band."""
    columns = [f"{DISTURBANCE}.{name}" for name in WRENCH_NAMES]
    if not all(column in frame for column in columns):
        return {}
    acting = np.flatnonzero(np.any(frame[columns].to_numpy() != 0.0, axis=1))
    if not acting.size:
        return {}
    onset = float(times[acting[0]])
    return {
        "disturbance_onset_s": onset,
        "recovery_time_s": recovery_time(times, position, onset),
        "recovery_band_m": RECOVERY_BAND_M,
    }


def compute_metrics(frame: pd.DataFrame) -> dict[str, float | int | None]:
    """The metrics of one run (SI units; keys say which)."""
    times = frame["time"].to_numpy()
    metrics: dict[str, float | int | None] = {}
    if has_tracking(frame):  # a scenario with a trajectory and the plant's pose
        position, orientation = tracking_errors(frame)
        after = times >= TRANSIENT_S - 1e-9
        metrics.update(
            {
                "rms_position_error_m": _rms(position),
                "rms_position_error_after_1s_m": _rms(position[after]),
                "max_position_error_after_1s_m": float(position[after].max()) if after.any() else math.nan,
                "rms_orientation_error_rad": _rms(orientation),
                "max_orientation_error_after_1s_rad": float(orientation[after].max()) if after.any() else math.nan,
                "settling_time_s": settling_time(times, position),
                "settling_band_m": SETTLING_BAND_M,
                "mean_position_error_last_2s_m": float(position[times >= times[-1] - STEADY_WINDOW_S].mean()),
            }
        )
        metrics.update(_disturbance_metrics(frame, times, position))
    force_columns = [f"{PLATFORM}.{name}" for name in FORCE_NAMES]
    if all(c in frame for c in force_columns):
        forces = frame[force_columns].to_numpy()
        metrics["max_abs_force_N"] = float(np.abs(forces[1:]).max()) if len(forces) > 1 else 0.0
    metrics["duration_s"] = float(times[-1] - times[0])
    metrics["steps"] = len(times) - 1
    kind = timed_controller(frame.columns, CONTROLLER)
    if kind is not None:
        metrics.update(_timing_metrics(frame, kind))
        metrics.update(_delay_metrics(frame, kind))
    return metrics


def _delay_metrics(frame: pd.DataFrame, kind: ControllerKind) -> dict[str, float | int]:
    """The loop delay the controller predicted with at the end, how often it changed, and when last."""
    column = f"{CONTROLLER}.{kind.delay_in_use}"
    if kind.delay_in_use is None or column not in frame or len(frame) < 2:
        return {}
    delays = frame[column].to_numpy()[1:]  # row 0: after initialization, before the first step
    changes = np.flatnonzero(np.diff(delays))
    times = frame["time"].to_numpy()[1:]
    return {
        "loop_delay_samples": int(delays[-1]),
        "loop_delay_switches": int(changes.size),
        "loop_delay_settled_s": float(times[changes[-1] + 1] - frame["time"].iloc[0]) if changes.size else 0.0,
    }


@dataclass(frozen=True)
class StepTimes:
    """A timed controller's wall time per step (s), one entry per step (row 0, before any, left out)."""

    kind: ControllerKind
    times: np.ndarray
    """When each step ended (s)."""
    feedback: np.ndarray
    preparation: np.ndarray | None
    """None where the controller has no preparation phase."""


def step_times(frame: pd.DataFrame) -> StepTimes | None:
    """The controller's feedback and preparation time per step, or None for a controller that times none."""
    kind = timed_controller(frame.columns, CONTROLLER)
    if kind is None:
        return None
    preparation = f"{CONTROLLER}.{kind.preparation_time}"
    return StepTimes(
        kind,
        frame["time"].to_numpy()[1:],  # row 0: after initialization, nothing solved yet
        frame[f"{CONTROLLER}.{kind.feedback_time}"].to_numpy()[1:],
        frame[preparation].to_numpy()[1:] if kind.preparation_time and preparation in frame else None,
    )


def _timing_metrics(frame: pd.DataFrame, kind: ControllerKind) -> dict[str, float | int]:
    """The controller's time per step (feedback, and with the preparation) and its solver failures."""
    timed = step_times(frame)
    solve_times = timed.feedback
    metrics: dict[str, float | int] = {
        "solve_time_median_s": float(np.median(solve_times)),
        "solve_time_max_s": float(solve_times.max()),
    }
    if kind.status and f"{CONTROLLER}.{kind.status}" in frame:
        metrics["solver_fallbacks"] = int(np.count_nonzero(frame[f"{CONTROLLER}.{kind.status}"].to_numpy()[1:]))
    if timed.preparation is not None:  # the whole work of a step: feedback and next preparation
        whole = solve_times + timed.preparation
        metrics["preparation_time_median_s"] = float(np.median(timed.preparation))
        metrics["step_time_median_s"] = float(np.median(whole))
        metrics["step_time_max_s"] = float(whole.max())
    return metrics
