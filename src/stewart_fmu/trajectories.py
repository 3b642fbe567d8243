"""Reference trajectories of the paper's Table 2 (docs/contract.md section 4), in metres about home.

Each trajectory gives the pose, its rate and its acceleration in closed form, so that the
reference preview and the inverse dynamics need no numerical differentiation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import HOME_HEIGHT_M

if TYPE_CHECKING:
    import casadi as ca

_AMPLITUDE_X = 0.07
_AMPLITUDE_EIGHT = 0.07
_AMPLITUDE_Z = 0.025
_OMEGA_Z = 4.0

# Each axis as (position, rate, acceleration), functions of time t (s), in m, m/s, m/s^2, and of
# the module whose sine and cosine they take: numpy for arrays, casadi for a symbol (the native
# Trajectory FMU's generated C; a command that only runs FMUs then never imports CasADi).
Axis = tuple[Callable[[Any, ModuleType], Any], ...]


def _sine(amplitude: float, omega: float = 1.0) -> Axis:
    return (
        lambda t, m: amplitude * m.sin(omega * t),
        lambda t, m: amplitude * omega * m.cos(omega * t),
        lambda t, m: -amplitude * omega**2 * m.sin(omega * t),
    )


def _cosine(amplitude: float) -> Axis:
    return (lambda t, m: amplitude * m.cos(t), lambda t, m: -amplitude * m.sin(t), lambda t, m: -amplitude * m.cos(t))


def _zero() -> Axis:
    return (lambda t, m: 0.0 * t,) * 3


# 0.07 sin t cos t = 0.035 sin 2t
_EIGHT = _sine(_AMPLITUDE_EIGHT / 2, 2.0)


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory: position in x, y and z about home; orientation reference zero."""

    name: str
    title: str
    x: Axis
    y: Axis
    z: Axis
    scale: float = 1.0

    def scaled(self, factor: float) -> Trajectory:
        """The same trajectory with every amplitude multiplied by ``factor``."""
        return dataclasses.replace(self, scale=factor)

    def evaluate(self, t: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference pose, rate and acceleration at times ``t`` (s), each of shape ``(n, 6)``."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        out = []
        for order in range(3):
            values = np.zeros((times.size, 6))
            for column, axis in enumerate((self.x, self.y, self.z)):
                values[:, column] = self.scale * axis[order](times, np)
            out.append(values)
        out[0][:, 2] += HOME_HEIGHT_M
        return out[0], out[1], out[2]

    def symbolic(self, t: ca.SX, scale: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Reference pose and rate (6 each) at time ``t`` (s), the amplitudes times ``scale``, as :meth:`evaluate`."""
        import casadi as ca  # (here: only a native build makes symbols)

        pose = ca.vertcat(*(scale * axis[0](t, ca) for axis in (self.x, self.y, self.z)), 0.0, 0.0, 0.0)
        pose[2] += HOME_HEIGHT_M
        rate = ca.vertcat(*(scale * axis[1](t, ca) for axis in (self.x, self.y, self.z)), 0.0, 0.0, 0.0)
        return pose, rate


TRAJECTORIES: dict[str, Trajectory] = {
    traj.name: traj
    for traj in (
        Trajectory("circle", "I - circle", _sine(_AMPLITUDE_X), _cosine(0.07), _zero()),
        Trajectory(
            "circle_osc", "II - oscillating circle", _sine(_AMPLITUDE_X), _cosine(0.10), _sine(_AMPLITUDE_Z, _OMEGA_Z)
        ),
        Trajectory("eight", "III - eight", _sine(_AMPLITUDE_X), _EIGHT, _zero()),
        Trajectory("eight_osc", "IV - oscillating eight", _sine(_AMPLITUDE_X), _EIGHT, _sine(_AMPLITUDE_Z, _OMEGA_Z)),
    )
}


def get_trajectory(name: str) -> Trajectory:
    """The trajectory called ``name``; :class:`ParameterError` listing the names otherwise."""
    if name not in TRAJECTORIES:
        raise ParameterError(f"trajectory = {name!r} is unknown; allowed: {', '.join(TRAJECTORIES)}")
    return TRAJECTORIES[name]
