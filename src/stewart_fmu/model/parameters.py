"""Physical parameters of the Stewart platform (docs/contract.md, sections 1-3).

:class:`PlatformParameters` is the one declaration of every physical value: its field names
are the FMU parameter names, and each field's metadata gives the unit, the description and
the allowed range that the FMU, the command line and the validation all read.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stewart_fmu.errors import ParameterError

HOME_HEIGHT_M = 0.5
"""Height of the platform frame above the base frame at the home pose (m)."""

GEOMETRY_NAMES = (
    "r_base",
    "r_platform",
    *(f"base_angle_{i}" for i in range(1, 7)),
    *(f"platform_angle_{i}" for i in range(1, 7)),
    "L_min",
    "L_max",
)
"""The parameters that inverse kinematics needs (a PID's parameters, for example)."""


def declare(
    default: float,
    unit: str,
    description: str,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> Any:
    """Declare one parameter (a dataclass field): default, unit, description, allowed range ``[low, high]``."""
    return field(
        default=default,
        metadata={"unit": unit, "description": description, "low": low, "high": high, "low_open": low_open},
    )


def _angle(default: float, what: str) -> Any:
    return declare(default, "deg", what, -360.0, 360.0)


@dataclass(frozen=True)
class PlatformParameters:
    """Every physical value of the platform model, in SI units (joint angles in degrees).

    The defaults are the paper's Table 1 and the values docs/contract.md fixes.
    """

    r_base: float = declare(0.5, "m", "Radius of the base joint circle", 0.0, 10.0, low_open=True)
    r_platform: float = declare(0.5, "m", "Radius of the platform joint circle", 0.0, 10.0, low_open=True)
    base_angle_1: float = _angle(-15.0, "Angle of base joint 1 on its circle")
    base_angle_2: float = _angle(15.0, "Angle of base joint 2 on its circle")
    base_angle_3: float = _angle(105.0, "Angle of base joint 3 on its circle")
    base_angle_4: float = _angle(135.0, "Angle of base joint 4 on its circle")
    base_angle_5: float = _angle(225.0, "Angle of base joint 5 on its circle")
    base_angle_6: float = _angle(255.0, "Angle of base joint 6 on its circle")
    platform_angle_1: float = _angle(-45.0, "Angle of platform joint 1 on its circle")
    platform_angle_2: float = _angle(45.0, "Angle of platform joint 2 on its circle")
    platform_angle_3: float = _angle(75.0, "Angle of platform joint 3 on its circle")
    platform_angle_4: float = _angle(165.0, "Angle of platform joint 4 on its circle")
    platform_angle_5: float = _angle(195.0, "Angle of platform joint 5 on its circle")
    platform_angle_6: float = _angle(285.0, "Angle of platform joint 6 on its circle")
    m_platform: float = declare(1.5, "kg", "Mass of the moving platform", 0.0, 1e4, low_open=True)
    I_platform_xx: float = declare(0.08, "kg.m2", "Platform inertia about its x axis", 0.0, 1e4, low_open=True)
    I_platform_yy: float = declare(0.08, "kg.m2", "Platform inertia about its y axis", 0.0, 1e4, low_open=True)
    I_platform_zz: float = declare(0.08, "kg.m2", "Platform inertia about its z axis", 0.0, 1e4, low_open=True)
    m_lower_pod: float = declare(0.1, "kg", "Mass of each lower pod (cylinder)", 0.0, 1e3)
    m_upper_pod: float = declare(0.1, "kg", "Mass of each upper pod (rod)", 0.0, 1e3)
    d_lower_pod: float = declare(0.15, "m", "Distance of the lower pod centre of mass from its base joint", 0.0, 10.0)
    d_upper_pod: float = declare(
        0.15, "m", "Distance of the upper pod centre of mass from its platform joint", 0.0, 10.0
    )
    I_pod_transverse: float = declare(
        0.00625, "kg.m2", "Inertia of each pod about a transverse axis through its centre of mass", 0.0, 1e3
    )
    I_pod_axial: float = declare(
        0.0, "kg.m2", "Inertia of each pod about the leg axis (at most 2 I_pod_transverse)", 0.0, 2e3
    )
    c_prismatic: float = declare(1.0, "N.s/m", "Viscous friction of each prismatic joint", 0.0, 1e5)
    f_coulomb_prismatic: float = declare(0.2, "N", "Coulomb friction force of each prismatic joint", 0.0, 1e5)
    tau_coulomb_universal: float = declare(
        0.005, "N.m", "Coulomb friction torque on each axis of each universal joint", 0.0, 1e4
    )
    tau_coulomb_spherical: float = declare(0.005, "N.m", "Coulomb friction torque of each spherical joint", 0.0, 1e4)
    v_smooth: float = declare(
        0.01, "m/s", "Speed scale of the tanh that smooths every Coulomb term (m/s or rad/s)", 0.0, 10.0, True
    )
    gravity: float = declare(9.81, "m/s2", "Gravitational acceleration along -z", 0.0, 100.0)
    L_min: float = declare(0.40, "m", "Shortest leg length of the actuator stroke", 0.0, 10.0, low_open=True)
    L_max: float = declare(0.75, "m", "Longest leg length of the actuator stroke", 0.0, 10.0, low_open=True)
    friction: bool = field(
        default=True, metadata={"unit": "", "description": "Switches all joint friction on (true) or off (false)"}
    )

    def __post_init__(self) -> None:
        self.validate()

    # -- access -------------------------------------------------------------------------
    @classmethod
    def names(cls) -> list[str]:
        """Names of all parameters, in the order of :meth:`to_vector`."""
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def specs(cls) -> Iterator[dataclasses.Field]:
        """The dataclass fields, whose metadata hold unit, description and range."""
        return iter(dataclasses.fields(cls))

    @property
    def base_angles_deg(self) -> np.ndarray:
        """Angles of the six base joints on their circle (deg)."""
        return np.array([getattr(self, f"base_angle_{i}") for i in range(1, 7)], dtype=float)

    @property
    def platform_angles_deg(self) -> np.ndarray:
        """Angles of the six platform joints on their circle (deg)."""
        return np.array([getattr(self, f"platform_angle_{i}") for i in range(1, 7)], dtype=float)

    def to_vector(self) -> np.ndarray:
        """All parameters as one float vector (``friction`` as 0 or 1), for CasADi functions."""
        return np.array([float(getattr(self, name)) for name in self.names()], dtype=float)

    def replace(self, **changes: Any) -> PlatformParameters:
        """A copy with some parameters changed (validated like a new instance)."""
        return dataclasses.replace(self, **changes)

    # -- validation ---------------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first parameter out of its range.

        Besides each parameter's own range: ``L_min < L_max``; each pod's centre of mass
        lies on the leg (``d <= L_min``); the platform inertia satisfies the triangle
        inequality of a rigid body; ``I_pod_axial <= 2 I_pod_transverse`` (docs/contract.md section 2:
        the largest axial inertia a rigid body with these transverse inertias can have).
        """
        validate_declared(self)
        if not self.L_min < self.L_max:
            raise ParameterError(f"L_max = {self.L_max} m must be greater than L_min = {self.L_min} m")
        for name in ("d_lower_pod", "d_upper_pod"):
            value = getattr(self, name)
            if value > self.L_min:
                raise ParameterError(
                    f"{name} = {value} m puts the pod's centre of mass beyond the shortest leg; "
                    f"allowed range [0, L_min = {self.L_min}] m"
                )
        inertia = {
            "I_platform_xx": self.I_platform_xx,
            "I_platform_yy": self.I_platform_yy,
            "I_platform_zz": self.I_platform_zz,
        }
        for name, value in inertia.items():
            others = sum(inertia.values()) - value
            if value > others * (1 + 1e-12):
                raise ParameterError(
                    f"{name} = {value} kg.m2 breaks the triangle inequality of a rigid body; "
                    f"allowed range (0, {others}] kg.m2 (the sum of the other two)"
                )
        axial_max = 2.0 * self.I_pod_transverse
        if self.I_pod_axial > axial_max * (1 + 1e-12):
            raise ParameterError(
                f"I_pod_axial = {self.I_pod_axial} kg.m2 is out of range; allowed range "
                f"[0, {axial_max:g}] kg.m2 (2 I_pod_transverse, the largest a rigid body can have)"
            )


def range_text(meta: Any) -> str:
    """The allowed range of a declared field as an interval: ``[0, 10]``, ``(0, inf]``."""
    return f"{'(' if meta['low_open'] else '['}{meta['low']:g}, {meta['high']:g}]"


def check_range(name: str, value: Any, meta: Any) -> None:
    """Raise :class:`ParameterError` unless ``value`` is a finite number in the range of ``meta``."""
    low, high, low_open = meta["low"], meta["high"], meta["low_open"]
    allowed = f"allowed range {range_text(meta)} {meta['unit']}".rstrip()
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} is not a number; {allowed}") from None
    if not math.isfinite(number):
        raise ParameterError(f"{name} = {number} is not finite; {allowed}")
    too_low = number <= low if low_open else number < low
    if too_low or number > high:
        raise ParameterError(f"{name} = {number:g} {meta['unit']} is out of range; {allowed}".replace("  ", " "))


def validate_declared(settings: Any) -> None:
    """Check every field of a dataclass declared with :func:`declare` against its range.

    Boolean fields must be Booleans; integer fields (their default is an ``int``) must be
    whole numbers.
    """
    for spec in dataclasses.fields(settings):
        value = getattr(settings, spec.name)
        if isinstance(spec.default, bool):
            if not isinstance(value, (bool, np.bool_)):
                raise ParameterError(f"{spec.name} = {value!r} is not a Boolean; allowed: true or false")
            continue
        check_range(spec.name, value, spec.metadata)
        if isinstance(spec.default, int) and float(value) != int(value):
            raise ParameterError(f"{spec.name} = {value!r} is not a whole number")
