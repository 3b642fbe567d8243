"""The IPOPT baseline solves the NMPC's problem; the NMPC benchmark runs (a few steps, no timing)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from stewart_fmu.control.nmpc import STATUS_SOLVED, Nmpc
from stewart_fmu.control.nmpc_baseline import IpoptNmpc, ResidualFunctions
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE

HORIZON = 4  # IPOPT runs in CasADi's virtual machine here: seconds per step at this horizon
BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_nmpc.py"


@pytest.fixture(scope="module")
def derivatives() -> ResidualFunctions:
    return ResidualFunctions.build(PlatformParameters())


def test_residual_derivatives_match_finite_differences(derivatives: ResidualFunctions) -> None:
    rng = np.random.default_rng(5)
    w = np.r_[HOME_POSE + rng.normal(0, 0.02, 6), rng.normal(0, 0.1, 6), rng.normal(4, 2, 6), rng.normal(0, 1, 6)]
    mu = rng.normal(0, 1, 6)
    jacobian = np.asarray(derivatives.jacobian(w, 0))
    hessian = np.asarray(derivatives.hessian(w, mu))
    step = 1e-6
    for j in range(24):
        delta = np.zeros(24)
        delta[j] = step
        plus, minus = (np.asarray(derivatives.residual(w + sign * delta)).ravel() for sign in (1, -1))
        assert np.allclose(jacobian[:, j], (plus - minus) / (2 * step), rtol=1e-5, atol=1e-6)
        grad_plus, grad_minus = (mu @ np.asarray(derivatives.jacobian(w + sign * delta, 0)) for sign in (1, -1))
        assert np.allclose(hessian[:, j], (grad_plus - grad_minus) / (2 * step), rtol=1e-5, atol=1e-5)


def test_ipopt_and_the_real_time_iteration_solve_the_same_problem(
    nmpc_functions: NmpcFunctions, derivatives: ResidualFunctions
) -> None:
    # A 1 mm step of the reference from rest: no bound is active and the problem nearly linear,
    # so the real-time iteration's first Gauss-Newton step lands close to IPOPT's converged
    # solution (its frozen-Jacobian sensitivities are 3 % off). A weight, bound or model that
    # differed between the two would move the forces by tens of percent of their change.
    settings = NmpcSettings(horizon=HORIZON, relinearise=HORIZON)
    state = np.r_[HOME_POSE, np.zeros(6)]
    reference = HOME_POSE + [0.001, 0, 0, 0, 0, 0]
    ipopt = IpoptNmpc(settings, functions=nmpc_functions, derivatives=derivatives)
    converged = ipopt.step(state, reference, np.zeros(6))
    iteration = Nmpc(settings, functions=nmpc_functions).step(state, reference, np.zeros(6))
    hold = np.asarray(
        nmpc_functions.hold(HOME_POSE, np.zeros(6), np.zeros(6), PlatformParameters().to_vector())
    ).ravel()
    change = np.abs(converged.force - hold).max()
    assert converged.status == STATUS_SOLVED and ipopt.solver.iterations[-1] > 1
    assert change > 0.3  # N: the step asks for real force
    assert 0 < np.abs(converged.force - iteration.force).max() < 0.08 * change  # measured 0.044 (0.023 of 0.53 N)


def test_benchmark_prints_its_tables(capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("bench_nmpc", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(
        ["--steps", "2", "--horizon", str(HORIZON), "--quality", "eight", "--uncompiled-steps", "1"]
        + ["--interpreted-baseline", "--no-scenario"]
    )
    out = capsys.readouterr().out
    for line in ("(a) real-time iteration", "(b) Opti + IPOPT", "ratio (b) / (a)", "eight", "where (a)'s step goes"):
        assert line in out
    ratio = float(out.split("ratio (b) / (a), median: ")[1].split(" x")[0])
    assert ratio > 1  # IPOPT to convergence is slower than one iteration, by far
