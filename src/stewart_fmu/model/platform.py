"""Numeric interface to the Stewart platform model: kinematics, dynamics, energy.

:class:`StewartPlatformModel` wraps the CasADi functions of :class:`StewartModel` for one set
of :class:`PlatformParameters` and checks its inputs, so that bad input gives a clear error.
"""

from __future__ import annotations

import math

import numpy as np

from stewart_fmu.errors import KinematicsError, ParameterError, StrokeError, check_finite
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import HOME_HEIGHT_M, PlatformParameters
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES, RATE_NAMES, WRENCH_NAMES

HOME_POSE = np.array([0.0, 0.0, HOME_HEIGHT_M, 0.0, 0.0, 0.0])
"""Home pose ``[x, y, z, roll, pitch, yaw]`` (m, rad)."""

ZERO_WRENCH = np.zeros(6)
ZERO_WRENCH.flags.writeable = False

MAX_ABS_PITCH_RAD = math.radians(80.0)
"""Pitch allowed by the Euler-angle coordinates, well short of their singularity at 90 deg."""

_VERTICAL_LEG_TOL = 1e-9


def _vector6(name: str | tuple[str, ...], value: object) -> np.ndarray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (6,):
        raise ParameterError(f"{name if isinstance(name, str) else 'vector'} must have 6 entries, got {array.size}")
    check_finite(name, array)
    return array


class StewartPlatformModel:
    """The platform model for one set of parameters, with checked numeric inputs.

    Parameters
    ----------
    params : PlatformParameters, optional
        Physical parameters; the defaults when omitted.
    functions : StewartModel, optional
        Already built CasADi functions to share (they do not depend on the parameters).

    """

    def __init__(self, params: PlatformParameters | None = None, functions: StewartModel | None = None) -> None:
        self.functions = functions if functions is not None else StewartModel()
        self.set_parameters(params if params is not None else PlatformParameters())

    def set_parameters(self, params: PlatformParameters) -> None:
        """Use other parameter values from now on (the CasADi functions are kept)."""
        params.validate()
        self.params = params
        self.p = params.to_vector()
        self._check_geometry()

    def _check_geometry(self) -> None:
        lengths = self.leg_lengths(HOME_POSE, check_stroke=False)
        legs = self._legs_at(HOME_POSE)
        for i in range(6):
            horizontal = math.hypot(legs[0, i], legs[1, i])
            if horizontal < _VERTICAL_LEG_TOL * max(lengths[i], 1e-12):
                raise ParameterError(
                    f"leg {i + 1} is vertical at the home pose, so its universal joint axis "
                    f"(e_z x n0) is undefined; change base_angle_{i + 1}, platform_angle_{i + 1} or the radii"
                )

    def _legs_at(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.functions.leg_vectors(q, self.p))

    # -- kinematics -----------------------------------------------------------------------
    def check_pose(self, q: object) -> np.ndarray:
        """Return ``q`` as a float array after checking it is finite and away from pitch = 90 deg."""
        pose = _vector6(POSE_NAMES, q)
        if abs(pose[4]) > MAX_ABS_PITCH_RAD:
            raise ParameterError(
                f"pitch = {pose[4]:.6g} rad is out of range; allowed range "
                f"[-{MAX_ABS_PITCH_RAD:.4f}, {MAX_ABS_PITCH_RAD:.4f}] rad (Euler angles are singular at 90 deg)"
            )
        return pose

    def check_stroke(self, lengths: np.ndarray, when: str = "") -> None:
        """Raise :class:`StrokeError` naming the first leg outside ``[L_min, L_max]``."""
        lo, hi = self.params.L_min, self.params.L_max
        for i, length in enumerate(lengths):
            if not lo <= length <= hi:
                raise StrokeError(
                    f"leg {i + 1} (L{i + 1}) length {length:.6g} m is outside the stroke [{lo:g}, {hi:g}] m{when}"
                )

    def leg_lengths(self, q: object, check_stroke: bool = True) -> np.ndarray:
        """Inverse kinematics: the six leg lengths (m) at pose ``q`` (m, rad).

        Raises
        ------
        StrokeError
            If ``check_stroke`` and a leg is outside the stroke (the pose is unreachable).

        """
        pose = self.check_pose(q)
        lengths = np.asarray(self.functions.leg_lengths(pose, self.p)).reshape(6)
        if check_stroke:
            self.check_stroke(lengths, f" at pose q = {np.array2string(pose, precision=4)}")
        return lengths

    def joints(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Base and platform joint centres in {B} at pose ``q``: two 3x6 arrays, a joint per column (m)."""
        base, top = self.functions.joints(self.check_pose(q), self.p)
        return np.asarray(base), np.asarray(top)

    def leg_jacobian(self, q: object) -> np.ndarray:
        """Leg-length Jacobian ``J = dL/dq`` (6x6) at pose ``q``."""
        return np.asarray(self.functions.leg_jacobian(self.check_pose(q), self.p))

    def leg_rates(self, q: object, qd: object) -> np.ndarray:
        """Rates of extension of the six legs ``L' = J q'`` (m/s)."""
        return np.asarray(self.functions.leg_rates(self.check_pose(q), _vector6(RATE_NAMES, qd), self.p)).reshape(6)

    def forward_kinematics(
        self, lengths: object, q_guess: object = HOME_POSE, tol: float = 1e-12, max_iter: int = 50
    ) -> np.ndarray:
        """Pose whose leg lengths are ``lengths`` (m), by Newton's method from ``q_guess``.

        Raises
        ------
        StrokeError
            If a requested length is outside the stroke.
        KinematicsError
            If Newton's method does not converge to ``tol`` (m) in ``max_iter`` iterations,
            or meets a singular Jacobian.

        """
        target = _vector6(LEG_NAMES, lengths)
        self.check_stroke(target, " (requested in forward kinematics)")
        q = self.check_pose(q_guess).copy()
        residual = math.inf
        for _ in range(max_iter):
            error = np.asarray(self.functions.leg_lengths(q, self.p)).reshape(6) - target
            residual = float(np.max(np.abs(error)))
            if residual <= tol:
                return q
            jacobian = np.asarray(self.functions.leg_jacobian(q, self.p))
            if np.linalg.cond(jacobian) > 1e12:
                raise KinematicsError(f"forward kinematics met a singular Jacobian at q = {q}")
            q = q - np.linalg.solve(jacobian, error)
            if not np.all(np.isfinite(q)) or abs(q[4]) > MAX_ABS_PITCH_RAD:
                break
        raise KinematicsError(
            f"forward kinematics did not converge: leg length residual {residual:.3g} m after "
            f"{max_iter} Newton iterations (allowed {tol:g} m); try a guess nearer the pose"
        )

    # -- dynamics -------------------------------------------------------------------------
    def mass_matrix(self, q: object) -> np.ndarray:
        """Inertia matrix ``M(q)`` (6x6)."""
        return np.asarray(self.functions.mass_matrix(self.check_pose(q), self.p))

    def forward_dynamics(self, q: object, qd: object, forces: object, wrench: object = ZERO_WRENCH) -> np.ndarray:
        """Pose accelerations ``q''`` (m/s2, rad/s2) under leg forces ``F`` (N) and an external wrench (N, N m)."""
        qdd = self.functions.forward_dynamics(
            self.check_pose(q),
            _vector6(RATE_NAMES, qd),
            _vector6(FORCE_NAMES, forces),
            _vector6(WRENCH_NAMES, wrench),
            self.p,
        )
        return np.asarray(qdd).reshape(6)

    def wrench_map(self, q: object) -> np.ndarray:
        """``E`` (6x6) at pose ``q``: ``E q'`` is the centre's velocity and the angular velocity in {B}."""
        return np.asarray(self.functions.wrench_map(self.check_pose(q), self.p))

    def inverse_dynamics(self, q: object, qd: object, qdd: object, wrench: object = ZERO_WRENCH) -> np.ndarray:
        """Leg forces ``F`` (N) that give the accelerations ``q''`` at ``(q, q')`` under an external wrench.

        ``wrench`` is the force (N) and moment (N m) on the platform centre, in {B}; the legs
        supply what it does not (``J^T F = tau - E^T w``).

        Raises
        ------
        KinematicsError
            At a singular pose, where ``J^T F = tau`` has no unique solution.

        """
        pose = self.check_pose(q)
        tau = np.asarray(
            self.functions.generalised_force(pose, _vector6(RATE_NAMES, qd), _vector6("qdd", qdd), self.p)
        ).reshape(6)
        load = _vector6(WRENCH_NAMES, wrench)
        if np.any(load):
            tau = tau - self.wrench_map(pose).T @ load
        jacobian = np.asarray(self.functions.leg_jacobian(pose, self.p))
        if np.linalg.cond(jacobian) > 1e12:
            raise KinematicsError(f"inverse dynamics at a singular pose q = {pose}: J is not invertible")
        return np.linalg.solve(jacobian.T, tau)

    def static_forces(self, q: object) -> np.ndarray:
        """Leg forces (N) that hold the platform at rest at pose ``q``."""
        return self.inverse_dynamics(q, np.zeros(6), np.zeros(6))

    def energy(self, q: object, qd: object) -> tuple[float, float]:
        """Kinetic and potential energy ``(K, U)`` (J) at ``(q, q')``."""
        kinetic, potential = self.functions.energy(self.check_pose(q), _vector6(RATE_NAMES, qd), self.p)
        return float(kinetic), float(potential)

    def friction_power(self, q: object, qd: object) -> float:
        """Power of all joint friction (W); never positive."""
        return float(self.functions.friction_power(self.check_pose(q), _vector6(RATE_NAMES, qd), self.p))
