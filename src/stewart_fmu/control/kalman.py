"""The NMPC's state and disturbance estimator: an extended Kalman filter on its prediction model.

The filter's state is ``z = [x; d; r]``: the platform's state ``x = [q; q']`` (12), a leg-force
disturbance ``d`` (6, N) that the prediction adds to the forces, and its rate ``r`` (6, N/s). Over
one sample the model is the NMPC's own RK4 interval driven by the forces plus ``d``, the
disturbance follows its rate, and the rate is a random walk::

    x+ = f(x, u + d),   d+ = d + h r,   r+ = r
    F  = [[A, B, 0], [0, I, h I], [0, 0, I]]

with ``A`` and ``B`` the interval's sensitivities, which the controller has at hand. The process
noise is white per sample: on the rates (``process_noise_velocity``, ``_angular_rate``, with
``h / 2`` of it on the pose), on ``d`` and on ``r``. A constant force is thus learned until the
prediction is right (integral action) and a changing one is followed with its rate.

The measurement is the state itself, with the white noise of its sensors (``noise_position`` ...);
with ``legs_only`` it is the state forward kinematics finds for the measured leg lengths and
rates, whose noise is the legs' mapped through the inverse leg Jacobian ``J^-1`` at the predicted
pose (to first order the same update as measuring the legs themselves). Leg rates that are
differences of the measured lengths (``leg_rates_from_lengths``) tell nothing the lengths do
not, and their noise is the lengths' own, not white: the filter then reads the pose alone and
estimates the rates from its sequence through the model (which halves the tracking error under
encoder noise against weighing them as white, docs/design.md). With every noise zero, the
defaults, the estimated state is the measured one and the filter only learns ``d`` and ``r``.

The gain of the next measurement needs no measurement: the preparation phase computes it with
the covariances (:func:`prepare_update`), and the feedback phase only takes the innovation in
(:func:`update`).
"""

from __future__ import annotations

import numpy as np

from stewart_fmu.control.nmpc_settings import NmpcSettings

STATE, DISTURBANCE, RATE = slice(0, 12), slice(12, 18), slice(18, 24)
SIZE = 24


def initial_covariance(settings: NmpcSettings) -> np.ndarray:
    """The covariance before the first measurement: that measurement's noise, a disturbance of the forces' range."""
    force_range = settings.F_max - settings.F_min
    return np.diag(
        np.concatenate(
            [
                np.diag(_state_noise(settings)),
                np.full(6, (force_range / 4) ** 2),
                np.full(6, settings.process_noise_disturbance_rate**2),
            ]
        )
    )


def _state_noise(settings: NmpcSettings) -> np.ndarray:
    """The measured pose and rates' noise covariance (12x12) when they are measured directly."""
    s = settings
    deviations = np.repeat([s.noise_position, s.noise_angle, s.noise_velocity, s.noise_angular_rate], 3)
    return np.diag(deviations**2)


def measured_rows(settings: NmpcSettings) -> slice:
    """The entries of the measured state the filter reads: all, or the pose alone (rates from lengths)."""
    return slice(0, 6) if settings.legs_only and settings.leg_rates_from_lengths else STATE


def measurement_noise(settings: NmpcSettings, leg_jacobian: np.ndarray | None) -> np.ndarray:
    """The covariance (12x12) of the measured state's noise.

    Parameters
    ----------
    settings : NmpcSettings
        The noise levels.
    leg_jacobian : numpy.ndarray or None
        ``J = dL/dq`` (6x6) at the predicted pose when the state comes from the legs (``legs_only``).

    """
    s = settings
    if leg_jacobian is None:
        return _state_noise(s)
    try:
        inverse = np.linalg.inv(leg_jacobian)
    except np.linalg.LinAlgError:  # (a singular pose: nothing is known from the legs there)
        inverse = np.linalg.pinv(leg_jacobian)
    legs = inverse @ inverse.T
    noise = np.zeros((12, 12))
    noise[:6, :6] = s.noise_leg**2 * legs
    noise[6:, 6:] = s.noise_leg_rate**2 * legs  # (unread when the rates are from the lengths)
    return noise


def process_noise(settings: NmpcSettings) -> np.ndarray:
    """The process noise covariance per sample (24x24, diagonal)."""
    s = settings
    rates = np.repeat([s.process_noise_velocity, s.process_noise_angular_rate], 3)
    return np.diag(
        np.concatenate(
            [
                (0.5 * s.sample_time * rates) ** 2,
                rates**2,
                np.full(6, s.process_noise_disturbance**2),
                np.full(6, s.process_noise_disturbance_rate**2),
            ]
        )
    )


def transition(a: np.ndarray, b: np.ndarray, sample_time: float) -> np.ndarray:
    """``F`` (24x24) from the interval's ``A`` (12x12) and ``B`` (12x6)."""
    f = np.eye(SIZE)
    f[STATE, STATE] = a
    f[STATE, DISTURBANCE] = b
    f[DISTURBANCE, RATE] = sample_time * np.eye(6)
    return f


def prepare_update(
    covariance: np.ndarray, f: np.ndarray, process: np.ndarray, noise: np.ndarray, rows: slice = STATE
) -> tuple[np.ndarray, np.ndarray]:
    """The next measurement's gain (24 x rows) and the covariance after it (24x24).

    Parameters
    ----------
    covariance : numpy.ndarray
        The covariance after this measurement (24x24).
    f : numpy.ndarray
        The transition to the next measurement (24x24).
    process, noise : numpy.ndarray
        Process noise per sample (24x24) and the next measurement's noise (12x12).
    rows : slice
        The entries of the measured state read (:func:`measured_rows`).

    """
    prior = f @ covariance @ f.T + process
    innovation = prior[rows, rows] + noise[rows, rows]
    try:
        gain = np.linalg.solve(innovation, prior[rows, :]).T
    except np.linalg.LinAlgError:  # (no noise anywhere: a singular innovation covariance)
        gain = prior[:, rows] @ np.linalg.pinv(innovation, hermitian=True)
    after = prior - gain @ innovation @ gain.T
    # C order, as a restored FMU state holds it: the update's product then rounds the same either way
    return np.ascontiguousarray(gain), 0.5 * (after + after.T)


def update(prior: np.ndarray, gain: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """The estimate (24) after a measurement (12): the prior plus the gain times the innovation.

    The gain's columns say which of the measured entries are read (the first 6 or all 12).
    """
    read = gain.shape[1]
    return prior + gain @ (measured[:read] - prior[:read])
