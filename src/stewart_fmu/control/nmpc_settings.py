"""Settings of the NMPC (docs/contract.md section 5): weights, bounds and horizon, one declaration each.

The field names are the NMPC FMU's parameter names. The paper's weights (eqs. 18-19) are
read in its display units, pose error in centimetres and degrees and forces in newtons, and
stored here in SI: ``Q = 10 / (0.01 m)^2 = 1e5 1/m^2`` on positions and
``Q = 5 / (pi/180 rad)^2`` on angles; ``R`` in ``1/N^2``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import declare, validate_declared
from stewart_fmu.names import POSE_NAMES

_PER_DEG2 = (180.0 / math.pi) ** 2


def _weight(default: float, unit: str, what: str) -> float:
    return declare(default, unit, what, 0.0, 1e12)


def _q(name: str, default: float, unit: str) -> float:
    return _weight(default, f"1/{unit}2", f"Weight Q on the squared tracking error of {name} (eq. 15)")


def _r(index: int, default: float) -> float:
    return declare(default, "1/N2", f"Weight R on (F{index} - u_s)^2 (eq. 15)", 0.0, 1e12, low_open=True)


def _s(index: int) -> float:
    return _weight(1e-3, "1/N2", f"Weight S on the squared force change of leg {index} per step (eq. 15)")


def _noise(unit: str, what: str) -> float:
    return declare(0.0, unit, f"Kalman filter: standard deviation of the white noise on {what}", 0.0, 1e3)


def _bound(default: float, unit: str, what: str) -> float:
    return declare(default, unit, what, -10.0, 10.0)


@dataclass(frozen=True)
class NmpcSettings:
    """Weights, bounds and horizon of the NMPC, in SI units."""

    horizon: int = declare(15, "", "Number of prediction intervals N", 2, 200)
    sample_time: float = declare(0.01, "s", "Length of each prediction interval", 1e-4, 1.0)
    relinearise: int = declare(
        2,
        "",
        "Intervals linearised afresh per step: the first (at the predicted measurement) and, in turn, "
        "relinearise - 1 others; the rest keep their sensitivities from an earlier step "
        "(horizon or more: every interval, the classic real-time iteration)",
        2,
        200,
    )
    Q_x: float = _q("x", 1e5, "m")
    Q_y: float = _q("y", 1e5, "m")
    Q_z: float = _q("z", 1e5, "m")
    Q_roll: float = _q("roll", 5 * _PER_DEG2, "rad")
    Q_pitch: float = _q("pitch", 5 * _PER_DEG2, "rad")
    Q_yaw: float = _q("yaw", 5 * _PER_DEG2, "rad")
    R_1: float = _r(1, 0.1)
    R_2: float = _r(2, 0.1)
    R_3: float = _r(3, 0.1)
    R_4: float = _r(4, 0.2)
    R_5: float = _r(5, 0.2)
    R_6: float = _r(6, 0.2)
    S_1: float = _s(1)
    S_2: float = _s(2)
    S_3: float = _s(3)
    S_4: float = _s(4)
    S_5: float = _s(5)
    S_6: float = _s(6)
    T_pose: float = _weight(1e9, "1/m2", "Weight T on the squared slack of the soft pose (workspace) bounds")
    T_leg: float = _weight(1e9, "1/m2", "Weight T on the squared slack of the soft leg-stroke bounds")
    F_min: float = declare(-20.0, "N", "Lower bound on every leg force (hard)", -1e4, 0.0)
    F_max: float = declare(20.0, "N", "Upper bound on every leg force (hard)", 0.0, 1e4)
    dF_max: float = declare(
        10.0, "N", "Bound on the change of each leg force from one step to the next", 0.0, 1e4, True
    )
    x_min: float = _bound(-0.2, "m", "Soft lower bound on x (workspace)")
    x_max: float = _bound(0.2, "m", "Soft upper bound on x (workspace)")
    y_min: float = _bound(-0.2, "m", "Soft lower bound on y (workspace)")
    y_max: float = _bound(0.2, "m", "Soft upper bound on y (workspace)")
    z_min: float = _bound(0.35, "m", "Soft lower bound on z (workspace)")
    z_max: float = _bound(0.65, "m", "Soft upper bound on z (workspace)")
    roll_min: float = _bound(-0.5, "rad", "Soft lower bound on roll")
    roll_max: float = _bound(0.5, "rad", "Soft upper bound on roll")
    pitch_min: float = _bound(-0.5, "rad", "Soft lower bound on pitch")
    pitch_max: float = _bound(0.5, "rad", "Soft upper bound on pitch")
    yaw_min: float = _bound(-0.5, "rad", "Soft lower bound on yaw")
    yaw_max: float = _bound(0.5, "rad", "Soft upper bound on yaw")
    offset_free: bool = declare(
        True,
        "",
        "Estimate the state and a leg-force disturbance (and its rate) with a Kalman filter and predict with "
        "them (integral action: no steady error under a constant model error or external force)",
    )
    bias_correction: bool = declare(
        False, "", "Add the bias of eqs. 13-14 (measured minus predicted pose; the paper's alternative)"
    )
    input_delay: int = declare(
        -1,
        "",
        "Samples from a measurement's instant to when the forces computed from it take effect: actuation "
        "(1 in Jacobi engines such as libcosim, ecos, OMSimulator) plus measurement delay (a sensor's); "
        "-1: found from the run's own data (0 to 5)",
        -1,
        10,
    )
    noise_position: float = _noise("m", "the measured x, y, z")
    noise_angle: float = _noise("rad", "the measured roll, pitch, yaw")
    noise_velocity: float = _noise("m/s", "the measured vx, vy, vz")
    noise_angular_rate: float = _noise("rad/s", "the measured droll, dpitch, dyaw")
    noise_leg: float = _noise("m", "each measured leg length (legs_only)")
    noise_leg_rate: float = _noise("m/s", "each measured leg rate (legs_only, when not from the lengths)")
    leg_rates_from_lengths: bool = declare(
        False,
        "",
        "The measured leg rates are differences of the measured lengths over the step (legs_only; the Kalman "
        "filter then reads the lengths alone)",
    )
    process_noise_velocity: float = declare(
        1e-4,
        "m/s",
        "Kalman filter: standard deviation per sample of the change of vx, vy, vz the model does not explain",
        0.0,
        10.0,
        low_open=True,
    )
    process_noise_angular_rate: float = declare(
        1e-4,
        "rad/s",
        "Kalman filter: standard deviation per sample of the change of droll, dpitch, dyaw the model does not explain",
        0.0,
        10.0,
        low_open=True,
    )
    process_noise_disturbance: float = declare(
        0.03,
        "N",
        "Kalman filter: standard deviation per sample of the change of each leg-force disturbance",
        0.0,
        1e4,
    )
    process_noise_disturbance_rate: float = declare(
        5.0,
        "N/s",
        "Kalman filter: standard deviation per sample of the change of each leg-force disturbance's rate "
        "(0: a constant disturbance model, no rate)",
        0.0,
        1e6,
    )
    legs_only: bool = declare(
        False,
        "",
        "Measure the leg lengths and rates (L1 .. dL6) only and recover the pose and its rates "
        "by forward kinematics (false: the pose and rates x .. dyaw)",
    )
    terminal_cost: bool = declare(
        True, "", "Terminal weight from the discrete Riccati equation at the reference (false: the stage weight)"
    )
    first_step_qps: int = declare(
        1,
        "",
        "QPs the first step may run when it starts from the plan prepared in initialization, its real-time "
        "budget (0: iterate until the plan converges, as a first step with no preparation does)",
        0,
        100,
    )

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def names(cls) -> list[str]:
        """Names of all settings (the FMU parameter names)."""
        return [f.name for f in dataclasses.fields(cls)]

    def replace(self, **changes: object) -> NmpcSettings:
        """A copy with some settings changed (validated)."""
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first setting out of its range."""
        validate_declared(self)
        if not self.F_min < self.F_max:
            raise ParameterError(f"F_max = {self.F_max} N must be greater than F_min = {self.F_min} N")
        for name in POSE_NAMES:
            low, high = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            if not low < high:
                raise ParameterError(f"{name}_max = {high} must be greater than {name}_min = {low}")

    # -- as arrays (built once per settings object, which is frozen; read-only) -------------
    def _array(self, template: str, keys: tuple[object, ...]) -> np.ndarray:
        array = np.array([float(getattr(self, template.format(k))) for k in keys])
        array.flags.writeable = False
        return array

    @functools.cached_property
    def Q(self) -> np.ndarray:
        """Diagonal of Q (1/m^2, 1/rad^2)."""
        return self._array("Q_{}", POSE_NAMES)

    @functools.cached_property
    def R(self) -> np.ndarray:
        """Diagonal of R (1/N^2)."""
        return self._array("R_{}", tuple(range(1, 7)))

    @functools.cached_property
    def S(self) -> np.ndarray:
        """Diagonal of S (1/N^2)."""
        return self._array("S_{}", tuple(range(1, 7)))

    @functools.cached_property
    def pose_lower(self) -> np.ndarray:
        """Soft lower bounds of the pose (m, rad)."""
        return self._array("{}_min", POSE_NAMES)

    @functools.cached_property
    def pose_upper(self) -> np.ndarray:
        """Soft upper bounds of the pose (m, rad)."""
        return self._array("{}_max", POSE_NAMES)
