"""An external wrench on the platform: none, a step, a sine, or band-limited random.

The random profile is white Gaussian noise through a first-order low-pass filter with its
corner at ``frequency``, sampled at the host's step, scaled so that each axis's standard
deviation is its amplitude; it is reproducible from ``seed`` (the same step sizes give the
same numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stewart_fmu.errors import check_step_size
from stewart_fmu.model.parameters import declare, validate_declared
from stewart_fmu.names import WRENCH_NAMES, WRENCH_UNITS

PROFILES = ("none", "step", "sine", "random")
"""The profiles, by their number (the ``profile`` parameter)."""
AMPLITUDE_NAMES = tuple(f"amplitude_{name.removesuffix('_ext')}" for name in WRENCH_NAMES)


def _amplitude(axis: str, unit: str) -> float:
    return declare(
        0.0,
        unit,
        f"Amplitude on {axis}: the step's size, the sine's amplitude, the random part's standard deviation",
        -1e4,
        1e4,
    )


@dataclass(frozen=True)
class DisturbanceSettings:
    """What the wrench does (the field names are the Disturbance FMU's parameter names)."""

    profile: int = declare(
        0, "", "Shape of the wrench: " + ", ".join(f"{i} {name}" for i, name in enumerate(PROFILES)), 0, 3
    )
    amplitude_Fx: float = _amplitude("Fx_ext", WRENCH_UNITS[0])
    amplitude_Fy: float = _amplitude("Fy_ext", WRENCH_UNITS[1])
    amplitude_Fz: float = _amplitude("Fz_ext", WRENCH_UNITS[2])
    amplitude_Mx: float = _amplitude("Mx_ext", WRENCH_UNITS[3])
    amplitude_My: float = _amplitude("My_ext", WRENCH_UNITS[4])
    amplitude_Mz: float = _amplitude("Mz_ext", WRENCH_UNITS[5])
    start_time: float = declare(0.0, "s", "Time from which the wrench acts (zero before)", 0.0, 1e6)
    frequency: float = declare(
        1.0, "Hz", "The sine's frequency, or the random profile's bandwidth (its low-pass corner)", 0.0, 1e3, True
    )
    seed: int = declare(0, "", "Seed of the random profile", 0, 2**31 - 1)

    def __post_init__(self) -> None:
        validate_declared(self)

    @property
    def amplitudes(self) -> np.ndarray:
        """The six amplitudes (N, N m)."""
        return np.array([getattr(self, name) for name in AMPLITUDE_NAMES], dtype=float)


class WrenchDisturbance:
    """The wrench of one :class:`DisturbanceSettings`, stepped with the host.

    Parameters
    ----------
    settings : DisturbanceSettings
        Profile, amplitudes, start, frequency and seed.
    time : float
        The time it starts at (s).

    """

    def __init__(self, settings: DisturbanceSettings, time: float = 0.0) -> None:
        self.settings = settings
        self._rng = np.random.default_rng(settings.seed)
        self._filtered = np.zeros(6)  # the random profile's low-pass state (unit variance once settled)
        self.wrench = self._value(time)

    def _value(self, time: float) -> np.ndarray:
        """The wrench at ``time`` (s) (N, N m); the random profile's is its filter's present value."""
        s = self.settings
        profile = PROFILES[s.profile]
        if profile == "none" or time < s.start_time:
            return np.zeros(6)
        if profile == "step":
            return s.amplitudes
        if profile == "sine":
            return s.amplitudes * math.sin(2 * math.pi * s.frequency * (time - s.start_time))
        return s.amplitudes * self._filtered

    def step(self, time: float, dt: float) -> np.ndarray:
        """Advance from ``time`` by ``dt`` (s); the wrench at the end of the step (N, N m)."""
        dt = check_step_size(dt)
        end = time + dt
        s = self.settings
        if PROFILES[s.profile] == "random" and end >= s.start_time:
            decay = math.exp(-2 * math.pi * s.frequency * dt)
            self._filtered = decay * self._filtered + math.sqrt(1 - decay**2) * self._rng.standard_normal(6)
        self.wrench = self._value(end)
        return self.wrench

    def snapshot(self) -> dict:
        """The internal state as plain data: the filter, the generator, the last wrench."""
        return {
            "filtered": self._filtered.tolist(),
            "rng": self._rng.bit_generator.state,
            "wrench": self.wrench.tolist(),
        }

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot`."""
        self._filtered = np.asarray(snapshot["filtered"], dtype=float).reshape(6)
        self._rng.bit_generator.state = snapshot["rng"]
        self.wrench = np.asarray(snapshot["wrench"], dtype=float).reshape(6)
