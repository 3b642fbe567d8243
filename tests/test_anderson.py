"""Anderson mixing finds the fixed point of maps whose plain iteration does not converge."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_fmu.control.anderson import AndersonMixing


def _iterate(mixing: AndersonMixing, image, start: np.ndarray, count: int) -> np.ndarray:
    """``count`` mixed steps of ``z = image(z)`` from ``start``; the last iterate."""
    iterate = start
    for _ in range(count):
        iterate = mixing.next(iterate, image(iterate))
    return iterate


def test_converges_where_the_plain_and_the_damped_iteration_do_not() -> None:
    # A linear map with eigenvalues from -2.5 to 0.9: the plain iteration diverges (|-2.5| > 1),
    # and so does the damped one (1 - 0.5 (1 + 2.5) = -0.75 converges, but 0.9 gives 0.95: slow).
    rng = np.random.default_rng(3)
    basis, _ = np.linalg.qr(rng.standard_normal((12, 12)))
    matrix = basis @ np.diag(np.linspace(-2.5, 0.9, 12)) @ basis.T
    offset = rng.standard_normal(12)
    fixed_point = np.linalg.solve(np.eye(12) - matrix, offset)

    def image(z: np.ndarray) -> np.ndarray:
        return matrix @ z + offset

    start = np.zeros(12)
    plain = _iterate(AndersonMixing(depth=0, damping=1.0), image, start, 40)
    damped = _iterate(AndersonMixing(depth=0, damping=0.5), image, start, 40)
    mixed = _iterate(AndersonMixing(depth=12, damping=0.5), image, start, 40)
    assert np.abs(plain - fixed_point).max() > 1.0
    assert np.abs(damped - fixed_point).max() > 1e-3
    assert np.abs(mixed - fixed_point).max() < 1e-10


def test_converges_on_a_nonlinear_map_that_overshoots() -> None:
    # z = g(z) with g(z) = -2 sin(z) + 1 per component: the slope at the fixed point is below -1.
    def image(z: np.ndarray) -> np.ndarray:
        return -2.0 * np.sin(z) + 1.0

    found = _iterate(AndersonMixing(), image, np.full(3, 0.2), 60)
    assert np.abs(image(found) - found).max() < 1e-12
    assert np.all(-2.0 * np.cos(found) < -1.0)  # a fixed point the plain iteration is repelled from


@pytest.mark.parametrize(("depth", "damping"), [(-1, 0.5), (5, 0.0), (5, 1.5)])
def test_refuses_settings_out_of_range(depth: int, damping: float) -> None:
    with pytest.raises(ValueError, match="depth"):
        AndersonMixing(depth, damping)
