"""The terminal weight's Riccati solver: the equation holds and the feedback it implies stabilises."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.riccati import solve_dare
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE


def test_riccati_solution_solves_the_equation_and_stabilises_the_platform(nmpc_functions: NmpcFunctions) -> None:
    settings, p = NmpcSettings(), nmpc_functions.model_vector(PlatformParameters().to_vector())
    q, r = np.diag(np.r_[settings.Q, np.zeros(6)]), np.diag(settings.R)
    moving = np.r_[HOME_POSE + [0.07, 0, 0, 0, 0, 0], [0, 0.07, 0, 0, 0, 0]]  # where the circle starts
    for state in (np.r_[HOME_POSE, np.zeros(6)], moving):
        force = np.asarray(nmpc_functions.hold(state[:6], state[6:], np.zeros(6), p)).ravel()
        _, a, b = (np.asarray(m) for m in nmpc_functions.stage(state, force, p, settings.sample_time))
        assert np.abs(np.linalg.eigvals(a)).max() > 1 - 1e-9  # the open loop is not asymptotically stable
        weight = solve_dare(a, b, q, r)
        gain = np.linalg.solve(r + b.T @ weight @ b, b.T @ weight @ a)
        residual = a.T @ weight @ a - a.T @ weight @ b @ gain + q - weight
        assert np.abs(residual).max() < 1e-9 * np.abs(weight).max()
        assert np.abs(np.linalg.eigvals(a - b @ gain)).max() < 1.0
        assert np.linalg.eigvalsh(weight).min() > -1e-9 * np.abs(weight).max()


def test_riccati_without_a_stabilising_solution_is_an_error() -> None:
    # An unstable mode that no input reaches: no stabilising solution exists.
    a, b = np.diag([1.5, 0.5]), np.array([[0.0], [1.0]])
    with pytest.raises(np.linalg.LinAlgError, match="no stabilising solution"):
        solve_dare(a, b, np.eye(2), np.eye(1))
