"""Reference trajectories of the paper's Table 2 (docs/contract.md section 4), in metres about home.

Each trajectory gives the pose, its rate and its acceleration in closed form, so that the
reference preview and the inverse dynamics need no numerical differentiation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import HOME_HEIGHT_M

_AMPLITUDE_X = 0.07
_AMPLITUDE_EIGHT = 0.07
_AMPLITUDE_Z = 0.025
_OMEGA_Z = 4.0

# Each axis as (position, rate, acceleration), functions of time t (s), in m, m/s, m/s^2: of
# numpy arrays, or of a CasADi symbol (the native Trajectory FMU's generated C).
Axis = tuple[Callable[[np.ndarray], np.ndarray], ...]


def _sin(t: np.ndarray | ca.SX) -> np.ndarray | ca.SX:
    return ca.sin(t) if isinstance(t, ca.SX) else np.sin(t)


def _cos(t: np.ndarray | ca.SX) -> np.ndarray | ca.SX:
    return ca.cos(t) if isinstance(t, ca.SX) else np.cos(t)


def _sine(amplitude: float, omega: float = 1.0) -> Axis:
    return (
        lambda t: amplitude * _sin(omega * t),
        lambda t: amplitude * omega * _cos(omega * t),
        lambda t: -amplitude * omega**2 * _sin(omega * t),
    )


def _cosine(amplitude: float) -> Axis:
    return (lambda t: amplitude * _cos(t), lambda t: -amplitude * _sin(t), lambda t: -amplitude * _cos(t))


def _zero() -> Axis:
    return (lambda t: 0.0 * t,) * 3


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
                values[:, column] = self.scale * axis[order](times)
            out.append(values)
        out[0][:, 2] += HOME_HEIGHT_M
        return out[0], out[1], out[2]

    def symbolic(self, t: ca.SX, scale: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Reference pose and rate (6 each) at time ``t`` (s), the amplitudes times ``scale``, as :meth:`evaluate`."""
        pose = ca.vertcat(*(scale * axis[0](t) for axis in (self.x, self.y, self.z)), 0.0, 0.0, 0.0)
        pose[2] += HOME_HEIGHT_M
        rate = ca.vertcat(*(scale * axis[1](t) for axis in (self.x, self.y, self.z)), 0.0, 0.0, 0.0)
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
