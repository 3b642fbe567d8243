"""The NMPC's problem is one declaration: every solver reads it, and a term or bound added to it reaches all."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control.condensing import CondensedQp
from stewart_fmu.control.nmpc import STATUS_SOLVED, Nmpc
from stewart_fmu.control.nmpc_baseline import IpoptNmpc, ResidualFunctions, opti_cost
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_problem import BOUNDS, COST_TERMS, FORCES, Bound, CostTerm, NmpcProblem, StageMap
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE
from stewart_fmu.trajectories import get_trajectory

RATE_WEIGHT = 40.0
"""Weight of the added term on the rates' tracking error (1/(m/s)^2, 1/(rad/s)^2)."""
RATE_TRACKING = CostTerm("rate tracking", StageMap.of_state("rates", np.eye(12)[6:]), (RATE_WEIGHT,) * 6, tracks=True)
TOTAL_FORCE = Bound("total force", StageMap.of_forces("sum of the forces", np.ones((1, 6))), (-5.0,), (5.0,))
"""A hard bound on a combination of the forces (a general row, not a variable bound): |F1 + .. + F6| <= 5 N."""


def _unbounded_minimiser(problem: NmpcProblem, controller: Nmpc, rng: np.random.Generator) -> dict:
    """The unbounded QP of a moving state solved by the Riccati recursion, the condensed QP and least squares."""
    run = nmpc_closed_loop(controller, "circle_osc", 30)  # a moving state, a previous force
    n, memory = problem.horizon, controller.memory
    a = memory.model_a + 0.01 * rng.standard_normal((n, 12, 12))
    b, affine = memory.model_b, 1e-3 * rng.standard_normal((n, 12))
    x0, target, hold = memory.states[1], rng.standard_normal((n, 12)) * 0.01, rng.standard_normal((n, 6))
    terminal = np.diag(rng.uniform(1.0, 1e4, 12))
    memory.terminal_weight, memory.previous_force = terminal, run["forces"][-1]

    def simulate(forces: np.ndarray, start: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        states, x = [], start
        for j in range(n):
            x = a[j] @ x + b[j] @ forces[6 * j : 6 * j + 6] + offsets[j]
            states.append(x)
        return np.array(states)

    # The oracle: the objective as stacked least squares, written here term by term.
    free = simulate(np.zeros(6 * n), x0, affine)
    response = np.stack([simulate(e, np.zeros(12), np.zeros((n, 12))) for e in np.eye(6 * n)], axis=-1)
    s = problem.settings
    node = [(np.sqrt(s.Q), slice(0, 6))]
    if RATE_TRACKING in problem.cost_terms:
        node.append((np.full(6, np.sqrt(RATE_WEIGHT)), slice(6, 12)))
    blocks = [
        (w[:, None] * response[j, rows], w * (target[j, rows] - free[j, rows]))
        for j in range(n - 1)
        for w, rows in node
    ]
    root = np.linalg.cholesky(terminal).T  # node N: the whole state
    blocks.append((root @ response[-1], root @ (target[-1] - free[-1])))
    blocks.append((np.diag(np.sqrt(np.tile(s.R, n))), np.sqrt(np.tile(s.R, n)) * hold.ravel()))
    change = np.eye(6 * n) - np.eye(6 * n, k=-6)
    previous = np.r_[memory.previous_force, np.zeros(6 * n - 6)]
    blocks.append((np.sqrt(np.tile(s.S, n))[:, None] * change, np.sqrt(np.tile(s.S, n)) * previous))
    rows, values = zip(*blocks, strict=True)
    expected = np.linalg.lstsq(np.vstack(rows), np.concatenate(values), rcond=None)[0]

    riccati, predicted = controller.solver.qp.minimise_unbounded(memory, x0, a, b, affine, target, hold)
    hessian, gradient = CondensedQp(problem).objective(response, free, target, hold, terminal, memory.previous_force)
    return {
        "expected": expected,
        "riccati": riccati,
        "condensed": np.linalg.solve(hessian, -gradient),
        "predicted": predicted,
        "simulated": simulate(riccati, x0, affine),
    }


@pytest.mark.parametrize("terms", [COST_TERMS, (*COST_TERMS, RATE_TRACKING)], ids=["eq. 15", "with rate tracking"])
def test_the_riccati_recursion_and_the_condensed_qp_minimise_the_declared_cost(
    nmpc_functions: NmpcFunctions, terms: tuple[CostTerm, ...]
) -> None:
    settings = NmpcSettings(horizon=6)
    controller = Nmpc(settings, functions=nmpc_functions, cost_terms=terms)
    result = _unbounded_minimiser(controller.problem, controller, np.random.default_rng(1))
    scale = max(1.0, np.abs(result["expected"]).max())
    assert np.abs(result["riccati"] - result["expected"]).max() < 1e-8 * scale
    assert np.abs(result["condensed"] - result["expected"]).max() < 1e-8 * scale
    assert np.abs(result["predicted"] - result["simulated"]).max() < 1e-12
    if RATE_TRACKING in terms:  # the added term changes the answer: it is not ignored somewhere
        plain = Nmpc(settings, functions=nmpc_functions)
        other = _unbounded_minimiser(plain.problem, plain, np.random.default_rng(1))
        assert np.abs(other["expected"] - result["expected"]).max() > 1e-3 * scale


def test_the_opti_cost_is_the_condensed_objective() -> None:
    # IPOPT's objective and the condensed QP's come from one declaration (here with a term added):
    # for states X = free + G U they differ by a constant, with and without a previous force;
    # the slack adds T s^2.
    problem = NmpcProblem(NmpcSettings(horizon=5), PlatformParameters(), (*COST_TERMS, RATE_TRACKING))
    n, rng = 5, np.random.default_rng(7)
    sensitivity, free = 1e-3 * rng.standard_normal((n, 12, 6 * n)), 1e-2 * rng.standard_normal((n, 12))
    target, hold = 1e-2 * rng.standard_normal((n, 12)), rng.standard_normal((n, 6))
    root = rng.standard_normal((12, 12))
    terminal = root @ root.T + np.eye(12)
    for previous in (None, rng.standard_normal(6)):
        u = ca.MX.sym("U", 6 * n)
        # Column j of the states is free_j + G_j U (column-major, as CasADi reshapes).
        states = ca.reshape(ca.DM(free.ravel()) + ca.DM(sensitivity.reshape(12 * n, 6 * n)) @ u, 12, n)
        forces = ca.reshape(u, 6, n)
        before = ca.horzcat(ca.DM.zeros(6) if previous is None else ca.DM(previous), forces[:, :-1])
        slack = ca.MX.sym("s", 12)
        has_previous = float(previous is not None)
        cost = opti_cost(problem, states, ca.DM(target.T), forces, ca.DM(hold.T), before, has_previous, terminal, slack)
        objective = ca.Function("objective", [u, slack], [cost])
        hessian, gradient = CondensedQp(problem).objective(sensitivity, free, target, hold, terminal, previous)
        values = [rng.standard_normal(6 * n) for _ in range(3)]
        opti = [float(objective(v, np.zeros(12))) for v in values]
        quadratic = [v @ hessian @ v + 2 * gradient @ v for v in values]
        scale = max(abs(q) for q in quadratic)
        assert abs((opti[1] - opti[0]) - (quadratic[1] - quadratic[0])) < 1e-9 * scale
        assert abs((opti[2] - opti[0]) - (quadratic[2] - quadratic[0])) < 1e-9 * scale
        s = rng.uniform(0, 1e-3, 12)
        assert float(objective(values[0], s)) - opti[0] == pytest.approx(problem.slack_weight @ s**2, rel=1e-9)


def _first_step_by_ipopt(
    settings: NmpcSettings, functions: NmpcFunctions, terms: tuple, bounds: tuple
) -> tuple[Nmpc, dict]:
    """IPOPT's first step from rest on the circle, and what its solver was given (the measured state, targets)."""
    ipopt = IpoptNmpc(
        settings,
        functions=functions,
        derivatives=ResidualFunctions.build(PlatformParameters()),
        tolerance=1e-10,
        cost_terms=terms,
        bounds=bounds,
    )
    given, solve = {}, ipopt.solver.solve

    def keep(memory, x0, intervals, target, hold, *budget):  # noqa: ANN001, ANN002, ANN202 - the solver's signature
        given.update(x0=x0, target=target, hold=hold, terminal=memory.terminal_weight)
        return solve(memory, x0, intervals, target, hold)

    ipopt.solver.solve = ipopt.solver.solve_converged = keep
    pose, rate, _ = get_trajectory("circle").evaluate(0.01)
    given["result"] = ipopt.step(np.r_[HOME_POSE, np.zeros(6)], pose[0], rate[0])
    return ipopt, given


def test_an_added_term_gives_the_first_step_ipopt_finds(nmpc_functions: NmpcFunctions) -> None:
    # The first step from rest on the circle, solved to convergence by the staged QP and by IPOPT.
    settings = NmpcSettings(horizon=8, relinearise=8)
    terms = (*COST_TERMS, RATE_TRACKING)
    _, ipopt = _first_step_by_ipopt(settings, nmpc_functions, terms, BOUNDS)
    pose, rate, _ = get_trajectory("circle").evaluate(0.01)
    staged = Nmpc(settings, functions=nmpc_functions, cost_terms=terms).step(ipopt["x0"], pose[0], rate[0])
    plain = Nmpc(settings, functions=nmpc_functions).step(ipopt["x0"], pose[0], rate[0])
    assert ipopt["result"].status == staged.status == STATUS_SOLVED and not staged.message
    assert np.abs(staged.force - ipopt["result"].force).max() < 1e-5  # N (measured 7e-8)
    assert np.abs(plain.force - staged.force).max() > 0.01  # the term changes the answer


def test_an_added_bound_holds_at_ipopt_s_optimum_of_the_staged_qp(nmpc_functions: NmpcFunctions) -> None:
    # A general row (the forces' sum) in DAQP's QP and in IPOPT's Opti. From rest this first step
    # has more than one local optimum, which the two iterations reach from different starts; so
    # the check is the optimality conditions: IPOPT's optimum, linearised exactly, is where the
    # staged QP's step is zero (a fixed point of the real-time iteration), and only with the bound.
    settings = NmpcSettings(horizon=8, relinearise=8)
    bounds = (*BOUNDS, TOTAL_FORCE)
    ipopt, given = _first_step_by_ipopt(settings, nmpc_functions, COST_TERMS, bounds)
    plan, states = ipopt.memory.plan, ipopt.memory.states
    assert given["result"].status == STATUS_SOLVED
    assert np.abs(plan.sum(axis=1)).max() == pytest.approx(5.0, abs=1e-6)  # active at every stage

    def step_from_the_optimum(declared_bounds: tuple) -> np.ndarray:
        controller = Nmpc(settings, functions=nmpc_functions, bounds=declared_bounds)
        memory = controller.memory
        memory.terminal_weight = given["terminal"]
        solver = controller.solver
        intervals = solver.shooting.linearise_every(memory, plan.copy(), states.copy(), exact=True)
        answer = solver.qp.solve(memory, given["x0"], intervals, given["target"], given["hold"])
        return answer.forces.reshape(plan.shape) - plan

    assert np.abs(step_from_the_optimum(bounds)).max() < 1e-6  # N (measured 1.8e-7: IPOPT's tolerance)
    assert np.abs(step_from_the_optimum(BOUNDS)).max() > 0.1  # without the bound the optimum moves


def test_a_declaration_that_does_not_fit_is_refused() -> None:
    with pytest.raises(ValueError, match="3 weights for 6 rows"):
        CostTerm("bad", FORCES, (1.0,) * 3, tracks=True)
    with pytest.raises(ValueError, match="cannot track"):
        CostTerm("bad", COST_TERMS[2].quantity, (1.0,) * 6, tracks=True)
    with pytest.raises(ValueError, match="not of both"):
        StageMap("bad", ((1.0,) * 12,), ((1.0,) * 6,), ((0.0,) * 6,))
    with pytest.raises(ValueError, match="6 entries"):
        Bound("bad", None, (0.4,), (0.75,) * 6)
    unknown = Bound("bad", FORCES, ("F_nope",) * 6, (1,) * 6)
    problem = NmpcProblem(NmpcSettings(), PlatformParameters(), bounds=(unknown,))
    with pytest.raises(ValueError, match="'F_nope' is neither"):
        problem.limits(problem.bounds[0])
