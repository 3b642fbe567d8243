"""The platform's state from its leg encoders: leg lengths and their rates to pose and pose rates.

Real platforms measure the leg lengths, not the pose. Forward kinematics has no closed form
for the 6-6 platform; Newton's method on ``L(q) = L_measured`` converges in two or three
iterations from a guess a sample away (the controller's prediction of this measurement),
and the rates follow from ``L' = J q'`` with the Jacobian at the pose found.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.errors import ParameterError, check_finite
from stewart_fmu.model.platform import HOME_POSE, MAX_ABS_PITCH_RAD
from stewart_fmu.names import LEG_NAMES, LEG_RATE_NAMES

NEWTON_TOLERANCE = 1e-12
"""Largest leg-length residual (m) of the pose returned."""
NEWTON_ITERATIONS = 20
"""Newton iterations allowed (from a guess a sample away, two or three are used)."""


class LegMeasurement:
    """Pose and pose rates from leg lengths and rates, by Newton's method.

    Parameters
    ----------
    legs : casadi.Function
        ``(x, p) -> (L, J)``: leg lengths (m) and ``J = dL/dq`` at the pose ``x[:6]``
        (:attr:`NmpcFunctions.legs`).

    """

    def __init__(self, legs: ca.Function) -> None:
        self._legs = BufferedFunction(legs)

    def _at(self, pose: np.ndarray, model: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        legs = self._legs
        legs.inputs[0][:6, 0] = pose
        legs.inputs[1][:, 0] = model
        legs()
        return legs.outputs[0][:, 0].copy(), legs.outputs[1].copy()

    def state(self, lengths: object, rates: object, model: np.ndarray, guess: object | None = None) -> np.ndarray:
        """``[q; q']`` (m, rad, m/s, rad/s) whose leg lengths and rates are the measured ones.

        Parameters
        ----------
        lengths, rates : array_like
            Measured ``L1 .. L6`` (m) and ``dL1 .. dL6`` (m/s).
        model : numpy.ndarray
            The model vector (:attr:`~stewart_fmu.control.nmpc_problem.NmpcProblem.model_vector`).
        guess : array_like, optional
            Pose (m, rad) to start Newton's method from; home when omitted.

        Raises
        ------
        ParameterError
            A measurement is NaN or infinite, or no pose has these leg lengths near the guess
            (Newton's method diverged, met a singular Jacobian or did not converge).

        """
        target = check_finite(LEG_NAMES, lengths)
        leg_rates = check_finite(LEG_RATE_NAMES, rates)
        pose = np.array(HOME_POSE if guess is None else guess, dtype=float).reshape(6)
        residual = np.inf
        for _ in range(NEWTON_ITERATIONS):
            found, jacobian = self._at(pose, model)
            error = found - target
            residual = float(np.max(np.abs(error)))
            if residual <= NEWTON_TOLERANCE:
                return np.concatenate([pose, np.linalg.solve(jacobian, leg_rates)])
            try:
                pose = pose - np.linalg.solve(jacobian, error)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(pose)) or abs(pose[4]) > MAX_ABS_PITCH_RAD:
                break
        shown = ", ".join(f"{v:.6g}" for v in target)
        raise ParameterError(
            f"forward kinematics found no pose for the measured leg lengths L1 .. L6 = [{shown}] m "
            f"(residual {residual:.3g} m, allowed {NEWTON_TOLERANCE:g} m); the measurement is not of this "
            "platform's geometry or jumped far from the predicted pose"
        )
