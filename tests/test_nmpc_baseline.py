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
from stewart_fmu.control.rti import RealTimeIteration
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE
from stewart_fmu.trajectories import get_trajectory

HORIZON = 8  # IPOPT runs in CasADi's virtual machine here: seconds per step at this horizon
BENCHMARK_HORIZON = 4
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


class _OneIteration(RealTimeIteration):
    """The real-time iteration with a first step of one Gauss-Newton step (as before it converged)."""

    def solve_converged(self, memory, x0, intervals, target, hold, iterations=0):  # noqa: ANN001, ANN201, ARG002
        """One QP, whatever the budget."""
        return self.solve(memory, x0, intervals, target, hold)


@pytest.mark.parametrize("trajectory", ["circle", "eight"])
def test_a_first_step_converges_to_the_solution_ipopt_finds(
    nmpc_functions: NmpcFunctions, derivatives: ResidualFunctions, trajectory: str
) -> None:
    # From rest, with the reference already moving (the circle's forces at their bounds): the
    # friction's tanh bends the dynamics within an interval, so one Gauss-Newton step with the
    # frozen sensitivities lands newtons away from the solution, and iterating it converges to
    # a point that is not the optimum. The first step, iterated with RK4's exact sensitivities,
    # is IPOPT's solution of the same problem (exact Hessians, to convergence).
    settings = NmpcSettings(horizon=HORIZON, relinearise=HORIZON)
    state = np.r_[HOME_POSE, np.zeros(6)]
    pose, rate, _ = get_trajectory(trajectory).evaluate(0.01)
    ipopt = IpoptNmpc(settings, functions=nmpc_functions, derivatives=derivatives, tolerance=1e-10)
    optimum = ipopt.step(state, pose[0], rate[0])
    first = Nmpc(settings, functions=nmpc_functions).step(state, pose[0], rate[0])
    one_step = Nmpc(settings, functions=nmpc_functions, solver=_OneIteration).step(state, pose[0], rate[0])
    assert optimum.status == first.status == STATUS_SOLVED and first.iterations > 1 and not first.message
    assert np.abs(first.force - optimum.force).max() < 1e-5  # N (measured 6e-8 and 1e-10)
    assert np.abs(one_step.force - optimum.force).max() > 0.3  # measured 3.9 and 0.51 N


def test_benchmark_prints_its_tables(capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("bench_nmpc", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(
        ["--steps", "2", "--horizon", str(BENCHMARK_HORIZON), "--quality", "eight", "--uncompiled-steps", "1"]
        + ["--interpreted-baseline", "--no-scenario"]
    )
    out = capsys.readouterr().out
    for line in ("(a) real-time iteration", "(b) Opti + IPOPT", "ratio (b) / (a)", "eight", "where (a)'s step goes"):
        assert line in out
    ratio = float(out.split("ratio (b) / (a), median: ")[1].split(" x")[0])
    assert ratio > 1  # IPOPT to convergence is slower than one iteration, by far
