"""The paper's PID in joint space (docs/contract.md section 5): one loop per leg.

Reference pose -> inverse kinematics -> reference leg lengths ``L_ref``; with ``e = L_ref - L``,
``F_i = kp e_i + ki int(e_i) dt + kd e_i'``, sampled every step. The error rate is
``e' = L_ref' - L'``: the measured leg rates and the reference lengths' change over the last
sample (so no derivative kick from the step in the reference at t = 0 beyond one sample).
No saturation by default; with ``saturate`` the forces are clipped to ``[-F_limit, F_limit]`` and
the integrator holds while the output is clipped in the direction of the error (anti-windup by
conditional integration).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.model.parameters import declare, validate_declared
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import LEG_NAMES, LEG_RATE_NAMES, POSE_NAMES

_REFERENCE_NAMES = tuple(f"{name}_ref" for name in POSE_NAMES)
MEASUREMENT_MARGIN = 2.0
"""Measured leg lengths are accepted up to this many times ``L_max`` (beyond: not this machine)."""
MAX_LEG_RATE = 100.0
"""Largest measured leg rate accepted (m/s)."""


def _check_within(names: tuple[str, ...], values: np.ndarray, low: float, high: float, unit: str) -> None:
    """Raise :class:`ParameterError` naming the first of ``values`` outside ``[low, high]``."""
    outside = np.flatnonzero((values < low) | (values > high))
    if outside.size:
        i = int(outside[0])
        raise ParameterError(
            f"{names[i]} = {values[i]:g} {unit} is out of range; allowed range [{low:g}, {high:g}] {unit}"
        )


@dataclass(frozen=True)
class PidSettings:
    """Gains and saturation of the PID (the field names are the PID FMU's parameter names)."""

    kp: float = declare(200.0, "N/m", "Proportional gain on each leg's length error", 0.0, 1e7)
    ki: float = declare(800.0, "N/(m.s)", "Integral gain on each leg's length error", 0.0, 1e8)
    kd: float = declare(10.0, "N.s/m", "Derivative gain on each leg's length error rate", 0.0, 1e6)
    saturate: bool = declare(False, "", "Clip the forces to [-F_limit, F_limit] with anti-windup")
    F_limit: float = declare(20.0, "N", "Force limit when saturate is true", 0.0, 1e5, low_open=True)

    def __post_init__(self) -> None:
        validate_declared(self)

    @classmethod
    def names(cls) -> list[str]:
        """Names of all settings."""
        return [f.name for f in dataclasses.fields(cls)]


class Pid:
    """Six independent PID loops on the leg lengths.

    Parameters
    ----------
    settings : PidSettings, optional
        Gains (the paper's by default).
    model : StewartPlatformModel, optional
        Its inverse kinematics turns the reference pose into leg lengths.

    """

    def __init__(self, settings: PidSettings | None = None, model: StewartPlatformModel | None = None) -> None:
        self.settings = settings or PidSettings()
        self.model = model or StewartPlatformModel()
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and forget the previous reference."""
        self.integral = np.zeros(6)
        self._previous_reference: np.ndarray | None = None

    def snapshot(self) -> dict:
        """The internal state as plain data: integrators and the previous reference lengths."""
        previous = None if self._previous_reference is None else self._previous_reference.tolist()
        return {"integral": self.integral.tolist(), "previous_reference": previous}

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot`."""
        self.integral = check_finite("integral", np.asarray(snapshot["integral"], dtype=float).reshape(6))
        previous = snapshot["previous_reference"]
        self._previous_reference = None if previous is None else np.asarray(previous, dtype=float).reshape(6)

    def step(self, pose_ref: object, lengths: object, rates: object, dt: float) -> np.ndarray:
        """Forces (N) for the next sample of ``dt`` (s).

        Parameters
        ----------
        pose_ref : array_like
            Reference pose (m, rad); unreachable poses raise :class:`~stewart_fmu.errors.StrokeError`.
        lengths, rates : array_like
            Measured leg lengths (m) and rates (m/s).
        dt : float
            Sample time (s), positive.

        """
        dt = check_step_size(dt)
        pose = check_finite(_REFERENCE_NAMES, pose_ref)
        measured = check_finite(LEG_NAMES, lengths)
        measured_rate = check_finite(LEG_RATE_NAMES, rates)
        longest = MEASUREMENT_MARGIN * self.model.params.L_max
        _check_within(LEG_NAMES, measured, 0.0, longest, "m")
        _check_within(LEG_RATE_NAMES, measured_rate, -MAX_LEG_RATE, MAX_LEG_RATE, "m/s")
        reference = self.model.leg_lengths(pose)  # StrokeError names the leg of an unreachable reference
        if self._previous_reference is None:
            reference_rate = np.zeros(6)
        else:
            reference_rate = (reference - self._previous_reference) / dt
        self._previous_reference = reference
        error = reference - measured
        s = self.settings
        integral = self.integral + error * dt
        force = s.kp * error + s.ki * integral + s.kd * (reference_rate - measured_rate)
        if s.saturate:
            clipped = np.clip(force, -s.F_limit, s.F_limit)
            # Conditional integration: hold the integrator of a loop pushed further into its limit.
            winding = (clipped != force) & (np.sign(error) == np.sign(force))
            integral = np.where(winding, self.integral, integral)
            force = clipped
        if not np.all(np.isfinite(force)):  # gains and step at the top of their ranges can still overflow
            i = int(np.flatnonzero(~np.isfinite(force))[0])
            raise ParameterError(f"F{i + 1} = {force[i]} is not finite: the gains and the step {dt:g} s overflow it")
        self.integral = integral
        return force
