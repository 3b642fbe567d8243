"""The estimator and the terminal weight in C give the Python controller's numbers on its own data.

The data are what the Python NMPC hands its Kalman filter and its Riccati equation in closed
loops with sensor noise, measuring the state or the legs (the pose alone read), so the C is
checked on the matrices it will meet, not on random ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control import kalman
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.riccati import solve_dare
from stewart_fmu.native.nmpc_estimate import NativeEstimator

NOISY = {"noise_position": 1e-5, "noise_angle": 1e-4, "noise_velocity": 1e-3, "noise_angular_rate": 1e-2}
"""Sensor noise (m, rad, m/s, rad/s) so that the filter weighs the measurement."""


@pytest.fixture(scope="module")
def estimator(native_nmpc_library: Path) -> NativeEstimator:
    return NativeEstimator(native_nmpc_library)


def _recorded_updates(settings: NmpcSettings, functions: NmpcFunctions, steps: int) -> list[tuple]:
    """Every ``kalman.prepare_update`` call of a closed loop: its arguments and the Python answer."""
    calls = []
    original = kalman.prepare_update

    def recording(covariance, f, process, noise, rows=kalman.STATE):  # noqa: ANN001, ANN202 - kalman's own
        answer = original(covariance, f, process, noise, rows)
        calls.append(((covariance.copy(), f.copy(), process.copy(), noise.copy(), rows), answer))
        return answer

    kalman.prepare_update = recording
    try:
        nmpc_closed_loop(Nmpc(settings, functions=functions), "circle", steps, prepare_next=True)
    finally:
        kalman.prepare_update = original
    return calls


@pytest.mark.parametrize(
    "settings",
    [
        NmpcSettings(**NOISY),
        NmpcSettings(legs_only=True, leg_rates_from_lengths=True, noise_leg=1e-5),
    ],
    ids=["state-measured", "legs-pose-read"],
)
def test_the_filter_gain_and_covariance_are_the_pythons(
    estimator: NativeEstimator, nmpc_functions: NmpcFunctions, settings: NmpcSettings
) -> None:
    calls = _recorded_updates(settings, nmpc_functions, 60)
    assert len(calls) >= 50
    worst_gain = worst_covariance = 0.0
    for (covariance, f, process, noise, rows), (gain, after) in calls:
        got_gain, got_after, singular = estimator.prepare_update(covariance, f, process, noise, rows)
        assert not singular
        # (relative to the innovation's conditioning: its variances span many decades, so any two
        # LU solves part by about the condition number times the rounding)
        innovation = (f @ covariance @ f.T + process)[rows, rows] + noise[rows, rows]
        scale = np.abs(gain).max() * np.linalg.cond(innovation)
        worst_gain = max(worst_gain, float(np.abs(got_gain - gain).max() / scale))
        worst_covariance = max(worst_covariance, float(np.abs(got_after - after).max() / np.abs(after).max()))
    assert worst_gain <= 1e-14 and worst_covariance <= 1e-12, (worst_gain, worst_covariance)


def test_a_singular_innovation_takes_the_pseudo_inverse_as_numpy(estimator: NativeEstimator) -> None:
    """No noise anywhere and a singular covariance: numpy's solve fails, both take the pseudo-inverse."""
    rng = np.random.default_rng(3)
    basis = rng.normal(size=(24, 24))
    basis[:3] = 0.0  # nothing known of x, y, z, nor any noise: the innovation's first rows are exactly zero
    covariance = basis @ basis.T
    f = kalman.transition(np.eye(12), rng.normal(size=(12, 6)) * 1e-3, 0.01)
    zero = np.zeros((24, 24))
    gain, after = kalman.prepare_update(covariance, np.eye(24), zero, np.zeros((12, 12)))
    got_gain, got_after, singular = estimator.prepare_update(
        covariance, np.eye(24), zero, np.zeros((12, 12)), kalman.STATE
    )
    assert singular
    np.testing.assert_allclose(got_gain, gain, rtol=0, atol=1e-9 * np.abs(gain).max())
    np.testing.assert_allclose(got_after, after, rtol=0, atol=1e-9 * np.abs(after).max())
    np.testing.assert_array_equal(estimator.transition(np.eye(12), f[:12, 12:18], 0.01), f)


def test_the_update_and_the_transition_are_the_pythons(estimator: NativeEstimator) -> None:
    rng = np.random.default_rng(7)
    for read in (6, 12):
        prior, gain, measured = rng.normal(size=24), rng.normal(size=(24, read)), rng.normal(size=12)
        np.testing.assert_allclose(
            estimator.update(prior, gain, measured), kalman.update(prior, gain, measured), atol=1e-14
        )
    a, b = rng.normal(size=(12, 12)), rng.normal(size=(12, 6))
    np.testing.assert_array_equal(estimator.transition(a, b, 0.01), kalman.transition(a, b, 0.01))


def test_the_terminal_weight_is_the_pythons(estimator: NativeEstimator, nmpc_functions: NmpcFunctions) -> None:
    """The Riccati equation of the model at rest at home and along the circle, and one with no solution."""
    controller = Nmpc(NmpcSettings(), functions=nmpc_functions)
    problem = controller.problem
    nmpc_closed_loop(controller, "circle", 30)
    for state, force in (
        (controller.memory.states[0], controller.memory.previous_force),
        (np.r_[0, 0, 0.55, np.zeros(9)], np.full(6, 10.0)),
    ):
        _, a, b = nmpc_functions.stage(state, force, problem.model_vector, 0.01)
        a, b = np.asarray(a), np.asarray(b)
        expected = solve_dare(a, b, problem.state_weight, problem.force_weight)
        got = estimator.solve_dare(a, b, problem.state_weight, problem.force_weight)
        assert got is not None
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # uncontrollable and unstable: no stabilising solution, in both
    unstable, blind = 1.1 * np.eye(12), np.zeros((12, 6))
    with pytest.raises(np.linalg.LinAlgError):
        solve_dare(unstable, blind, problem.state_weight, problem.force_weight)
    assert estimator.solve_dare(unstable, blind, problem.state_weight, problem.force_weight) is None
