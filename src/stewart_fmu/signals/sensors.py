"""Sensors between the plant and a controller: white noise, encoder quantisation, whole-sample delay.

The channels are the plant's 24 outputs: pose, pose rates, leg lengths, leg rates. Each gets
white Gaussian noise of its group's standard deviation (reproducible from ``seed``); the leg
lengths are then rounded to the encoder's resolution; with ``leg_rates_from_lengths`` the leg
rates are the 100 Hz difference of the measured lengths (as a controller that reads encoders
gets them), not the plant's rates with noise. The result is delayed by whole samples. With
no noise, no resolution and no delay every value passes through exactly.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.model.parameters import declare, validate_declared
from stewart_fmu.names import PLANT_OUTPUT_NAMES

_LEGS = slice(12, 18)
_LEG_RATES = slice(18, 24)


def _noise(unit: str, what: str) -> float:
    return declare(0.0, unit, f"Standard deviation of the white noise on {what}", 0.0, 1e3)


def _check_rates(rates: np.ndarray, before: np.ndarray, after: np.ndarray, dt: float) -> None:
    """Refuse leg rates from the lengths that overflow (lengths too far apart for the step)."""
    bad = np.flatnonzero(~np.isfinite(rates))
    if bad.size:
        i = int(bad[0])
        raise ParameterError(
            f"{PLANT_OUTPUT_NAMES[18 + i]} from the lengths is not finite: {PLANT_OUTPUT_NAMES[12 + i]} went from "
            f"{float(before[i])!r} m to {float(after[i])!r} m in {float(dt)!r} s; "
            "allowed: lengths whose change over the step is finite"
        )


@dataclass(frozen=True)
class SensorSettings:
    """Noise, resolution and delay (the field names are the Sensors FMU's parameter names)."""

    noise_position: float = _noise("m", "x, y, z")
    noise_angle: float = _noise("rad", "roll, pitch, yaw")
    noise_velocity: float = _noise("m/s", "vx, vy, vz")
    noise_angular_rate: float = _noise("rad/s", "droll, dpitch, dyaw")
    noise_leg: float = _noise("m", "each leg length")
    noise_leg_rate: float = _noise("m/s", "each leg rate (when not from the lengths)")
    leg_resolution: float = declare(0.0, "m", "Encoder resolution: leg lengths are rounded to it (0: none)", 0.0, 1.0)
    leg_rates_from_lengths: bool = declare(
        False, "", "Leg rates as the difference of the measured lengths over the step (true) or measured (false)"
    )
    delay_samples: int = declare(0, "", "Whole samples by which every measurement is delayed", 0, 1000)
    seed: int = declare(0, "", "Seed of the noise", 0, 2**31 - 1)

    def __post_init__(self) -> None:
        validate_declared(self)

    @property
    def deviations(self) -> np.ndarray:
        """The noise's standard deviation on each of the 24 channels."""
        groups = (
            self.noise_position,
            self.noise_angle,
            self.noise_velocity,
            self.noise_angular_rate,
            self.noise_leg,
            self.noise_leg_rate,
        )
        return np.repeat(np.array(groups, dtype=float), 3 * np.array([1, 1, 1, 1, 2, 2]))


class Sensors:
    """The measurement of the plant's outputs, sample by sample.

    Parameters
    ----------
    settings : SensorSettings
        Noise, resolution, delay and seed.

    """

    def __init__(self, settings: SensorSettings) -> None:
        self.settings = settings
        self._deviations = settings.deviations
        self._rng = np.random.default_rng(settings.seed)
        self._previous_lengths: np.ndarray | None = None
        self._queue: deque[np.ndarray] = deque(maxlen=settings.delay_samples + 1)
        self.measured: np.ndarray | None = None

    def measure(self, true_values: object, dt: float) -> np.ndarray:
        """The measurement of ``true_values`` (the 24 channels) taken now, given out after the delay.

        ``dt`` (s) is the sample time (for the leg rates from the lengths; the first sample
        keeps its measured rates). Before the delay has filled, the first measurement is
        repeated.
        """
        dt = check_step_size(dt)
        values = check_finite(PLANT_OUTPUT_NAMES, true_values).copy()
        s = self.settings
        noisy = self._deviations > 0
        if noisy.any():  # (no draw at all without noise: exact pass-through)
            values[noisy] += self._deviations[noisy] * self._rng.standard_normal(int(noisy.sum()))
        if s.leg_resolution > 0:
            with np.errstate(over="ignore"):
                counts = values[_LEGS] / s.leg_resolution
            # (a length whose count of resolution steps overflows is coarser than the resolution: kept)
            values[_LEGS] = np.where(np.isfinite(counts), np.round(counts) * s.leg_resolution, values[_LEGS])
        if s.leg_rates_from_lengths:
            lengths = values[_LEGS].copy()
            if self._previous_lengths is not None:
                with np.errstate(over="ignore", invalid="ignore"):
                    rates = (lengths - self._previous_lengths) / dt
                _check_rates(rates, self._previous_lengths, lengths, dt)
                values[_LEG_RATES] = rates
            self._previous_lengths = lengths
        if not self._queue:
            self._queue.extend([values] * s.delay_samples)
        self._queue.append(values)
        self.measured = self._queue[0]
        return self.measured

    def snapshot(self) -> dict:
        """The internal state as plain data: the generator, the last lengths, the delay line."""
        return {
            "rng": self._rng.bit_generator.state,
            "previous_lengths": None if self._previous_lengths is None else self._previous_lengths.tolist(),
            "queue": [entry.tolist() for entry in self._queue],
            "measured": None if self.measured is None else self.measured.tolist(),
        }

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot`."""
        self._rng.bit_generator.state = snapshot["rng"]
        previous = snapshot["previous_lengths"]
        self._previous_lengths = None if previous is None else np.asarray(previous, dtype=float)
        self._queue.clear()
        self._queue.extend(np.asarray(entry, dtype=float) for entry in snapshot["queue"])
        measured = snapshot["measured"]
        self.measured = None if measured is None else np.asarray(measured, dtype=float)
