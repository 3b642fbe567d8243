"""The controllers' cores: PID (stability, anti-windup) and NMPC (bounds, tracking, sensitivities, failure)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc import STATUS_FALLBACK, STATUS_SOLVED, Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_problem import NmpcProblem
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.pid import Pid, PidSettings
from stewart_fmu.control.staged_qp import _set_rows
from stewart_fmu.controllers import PID_SCENARIO_KD
from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.trajectories import get_trajectory

H = 0.01
HOME = np.array(HOME_POSE)


def _hold_home_with_pid(gains: PidSettings, model: StewartPlatformModel, steps: int) -> np.ndarray:
    plant = Plant(model, q0=[0.01, 0, 0.5, 0, 0, 0.01], stroke_is_error=False)
    pid = Pid(gains, model)
    errors = []
    for _ in range(steps):
        plant.step(pid.step(HOME, plant.leg_lengths, plant.leg_rates, H), H)
        errors.append(np.abs(plant.pose - HOME).max())
    return np.array(errors)


def test_paper_pid_gains_break_the_routh_criterion_of_the_heaviest_leg_mode(model: StewartPlatformModel) -> None:
    # Per leg, m s^3 + kd s^2 + kp s + ki is stable only if kd kp > m ki; m is an eigenvalue of
    # the leg-space mass matrix J^-T M J^-1.
    jacobian_inverse = np.linalg.inv(model.leg_jacobian(HOME))
    leg_masses = np.linalg.eigvalsh(jacobian_inverse.T @ model.mass_matrix(HOME) @ jacobian_inverse)
    paper = PidSettings()
    critical_kd = leg_masses.max() * paper.ki / paper.kp
    assert paper.kd < critical_kd < PID_SCENARIO_KD
    # ... and the simulation agrees: the paper's gains let a 1 cm offset grow, the scenario's damp it.
    paper_errors = _hold_home_with_pid(paper, model, 400)
    scenario_errors = _hold_home_with_pid(PidSettings(kd=PID_SCENARIO_KD), model, 400)
    assert paper_errors[-50:].max() > paper_errors[0]
    assert scenario_errors[-1] < 0.05 * scenario_errors[0]


def test_pid_saturation_clips_and_holds_the_integrator(model: StewartPlatformModel) -> None:
    pid = Pid(PidSettings(saturate=True, F_limit=5.0), model)
    lengths = model.leg_lengths(HOME)
    far = HOME + np.array([0, 0, 0.1, 0, 0, 0])  # legs 10 cm longer: +20 N unclipped from kp alone
    for _ in range(10):
        force = pid.step(far, lengths, np.zeros(6), H)
        assert np.all(np.abs(force) <= 5.0)
    assert np.allclose(pid.integral, pid.integral[0])  # held after the first step, not wound up
    assert np.all(pid.integral < 0.1 * 10 * H)


def test_pid_bad_input_names_the_variable(model: StewartPlatformModel) -> None:
    with pytest.raises(ParameterError, match="L3 = nan"):
        Pid(model=model).step(HOME, [0.56, 0.56, np.nan, 0.56, 0.56, 0.56], np.zeros(6), H)
    with pytest.raises(ParameterError, match="kd = -1"):
        PidSettings(kd=-1.0)
    # Found by the property test: a huge finite length made the force -inf.
    with pytest.raises(ParameterError, match=r"L1 = 8.6\d*e\+305 m is out of range; allowed range \[0, 1.5\] m"):
        Pid(model=model).step(HOME, [8.64e305, 0.56, 0.56, 0.56, 0.56, 0.56], np.zeros(6), H)
    with pytest.raises(ParameterError, match="dL2 = 1000 m/s is out of range"):
        Pid(model=model).step(HOME, np.full(6, 0.56), [0, 1000, 0, 0, 0, 0], H)


def test_nmpc_settings_name_the_bad_value() -> None:
    with pytest.raises(ParameterError, match="horizon = 1"):
        NmpcSettings(horizon=1)
    with pytest.raises(ParameterError, match="F_max = -5"):
        NmpcSettings(F_max=-5.0)
    with pytest.raises(ParameterError, match="x_max"):
        NmpcSettings(x_min=0.1, x_max=0.05)


def test_nmpc_tracks_the_circle_within_bounds(nmpc_functions: NmpcFunctions) -> None:
    run = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "circle", 120)
    assert np.all(np.abs(run["forces"]) <= 20.0)
    assert np.all(run["status"] == STATUS_SOLVED)
    assert run["errors"][0] > 0.02  # starts 7 cm off the reference
    assert run["errors"][60:].max() < 1e-4  # settled within 0.6 s to better than 0.1 mm


def test_nmpc_soft_workspace_bound_holds_the_platform_back(nmpc_functions: NmpcFunctions) -> None:
    # The circle reaches x = 7 cm at t = pi/2; a soft bound at 3 cm keeps the platform there.
    bounded = nmpc_closed_loop(Nmpc(NmpcSettings(x_max=0.03), functions=nmpc_functions), "circle", 200)
    assert np.all(bounded["status"] == STATUS_SOLVED)
    assert 0.029 < bounded["poses"][:, 0].max() < 0.031  # measured 3.01 cm with T = 1e9 1/m^2
    free = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "circle", 200)
    assert free["poses"][:, 0].max() > 0.069


def test_nmpc_prediction_with_mismatched_mass_still_tracks(nmpc_functions: NmpcFunctions) -> None:
    wrong = PlatformParameters(m_platform=1.8)  # 20 % heavier than the plant
    run = nmpc_closed_loop(Nmpc(params=wrong, functions=nmpc_functions), "circle", 150)
    assert np.all(np.abs(run["forces"]) <= 20.0)
    assert run["errors"][100:].max() < 2e-3


def test_nmpc_nan_measurement_names_the_input(nmpc_functions: NmpcFunctions) -> None:
    state = np.r_[HOME, np.zeros(6)]
    state[7] = np.nan
    with pytest.raises(ParameterError, match="vy = nan"):
        Nmpc(functions=nmpc_functions).step(state, HOME, np.zeros(6))


def test_nmpc_qp_failure_applies_the_shifted_plan_and_reports_it(nmpc_functions: NmpcFunctions) -> None:
    # A small force-change bound makes the unbounded minimiser infeasible, so the QPs are needed.
    controller = Nmpc(NmpcSettings(dF_max=0.5), functions=nmpc_functions)
    state = np.r_[HOME, np.zeros(6)]
    first = controller.step(state, HOME + [0.01, 0, 0, 0, 0, 0], np.zeros(6))
    plan = controller.memory.plan.copy()

    def broken() -> int:
        raise RuntimeError("Ill-posed problem detected")

    for qp in (controller.solver.qp.qp_range, controller.solver.qp.qp_tracking, controller.solver.qp.qp):
        qp.__class__ = type("Broken", (type(qp),), {"__call__": lambda self: broken()})
    second = controller.step(state, HOME + [0.01, 0, 0, 0, 0, 0], np.zeros(6))
    assert first.status == STATUS_SOLVED and second.status == STATUS_FALLBACK
    assert "shifted previous plan" in second.message
    assert np.allclose(second.force, np.clip(plan[1], first.force - 0.5, first.force + 0.5))


def _tracking_qps_both_ways(controller: Nmpc, steps: int) -> list[tuple[bool, np.ndarray, np.ndarray]]:
    """Every tracking QP of ``steps`` circle steps: whether the forces' range alone answered it, its
    forces, and the forces of the same QP solved with the rows (the force change bound) as well."""
    staged = controller.solver.qp
    solve, tracking_qp = staged.run_qp, staged._tracking_qp
    rows_solved, checked = [0], []

    def run_qp(qp: BufferedFunction) -> tuple:
        rows_solved[0] += qp is staged.qp_tracking
        return solve(qp)

    def with_rows_too(hard: list, hessian: np.ndarray, gradient: np.ndarray, keeps_rows: object) -> np.ndarray:
        before = rows_solved[0]
        forces = tracking_qp(hard, hessian, gradient, keeps_rows)
        alone = rows_solved[0] == before
        tracking = staged.qp_tracking
        tracking.input("h")[:] = hessian
        tracking.input("g")[:, 0] = gradient
        _set_rows(tracking, hard, 0, forces.size)
        checked.append((alone, forces, staged.run_qp(tracking)[0]))
        return forces

    staged.run_qp, staged._tracking_qp = run_qp, with_rows_too
    nmpc_closed_loop(controller, "circle", steps)
    return checked


def test_the_qp_with_the_force_range_alone_answers_as_the_one_with_the_rows(nmpc_functions: NmpcFunctions) -> None:
    # The tracking QP is solved with the forces' range alone first; an answer that keeps the
    # rows left out must be the QP's with them. By default the range alone answers every
    # tracking QP of a circle's first steps (the first one converged: many QPs); with
    # dF_max = 2 some break the change bound and are solved again with the rows.
    for settings, rows_needed in ((NmpcSettings(), False), (NmpcSettings(dF_max=2.0), True)):
        checked = _tracking_qps_both_ways(Nmpc(settings, functions=nmpc_functions), 15)
        assert len(checked) >= 5 and all(alone for alone, _, _ in checked) != rows_needed
        for _, forces, with_rows in checked:
            assert np.max(np.abs(forces - with_rows)) <= 1e-9


def test_nmpc_keeps_the_force_change_bound_while_catching_up(nmpc_functions: NmpcFunctions) -> None:
    # The circle starts 7 cm off: the bound on the change per step is active for many steps.
    run = nmpc_closed_loop(Nmpc(NmpcSettings(dF_max=1.0), functions=nmpc_functions), "circle", 100)
    changes = np.abs(np.diff(run["forces"], axis=0))
    assert np.all(run["status"] == STATUS_SOLVED)
    assert changes.max() <= 1.0 + 1e-9
    assert np.sum(changes > 0.999) > 50  # it was active, not merely respected
    assert np.all(np.abs(run["forces"]) <= 20.0)


def test_reusing_interval_sensitivities_tracks_like_relinearising_every_interval(
    nmpc_functions: NmpcFunctions,
) -> None:
    reused = nmpc_closed_loop(Nmpc(NmpcSettings(relinearise=2), functions=nmpc_functions), "circle_osc", 150)
    every = nmpc_closed_loop(Nmpc(NmpcSettings(relinearise=15), functions=nmpc_functions), "circle_osc", 150)
    rms_reused, rms_every = (np.sqrt(np.mean(run["errors"][100:] ** 2)) for run in (reused, every))
    assert abs(rms_reused / rms_every - 1) < 0.05  # measured +1.4 %
    # Different Gauss-Newton steps, the same solution: apart in the transient, together after it.
    assert np.abs(reused["forces"][100:] - every["forces"][100:]).max() < 1e-2  # N


def _count_linearised_intervals(controller: Nmpc) -> list[int]:
    """Record how many intervals each call of the controller's stage maps linearises."""
    counts: list[int] = []
    shooting = controller.solver.shooting
    for stage in (shooting.stage_all, shooting.stage_fresh):
        stage.__class__ = type(
            "Counted",
            (BufferedFunction,),
            {"__call__": lambda self: counts.append(self.inputs[0].shape[1]) or BufferedFunction.__call__(self)},
        )
    return counts


def test_preparing_the_next_step_ahead_gives_the_same_forces(nmpc_functions: NmpcFunctions) -> None:
    # The preparation phase needs no measurement: done after each step or left to the next one
    # (which then does it first), the same numbers; the step that had it prepared does less.
    ahead = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "eight_osc", 60, prepare=True, prepare_next=True)
    lazily = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "eight_osc", 60, prepare=True)
    assert np.array_equal(ahead["forces"], lazily["forces"])
    assert np.all(ahead["status"] == STATUS_SOLVED)
    counted = Nmpc(functions=nmpc_functions)
    counts = _count_linearised_intervals(counted)
    nmpc_closed_loop(counted, "eight_osc", 3, prepare_next=True)
    # a cold step, then the preparations alone: the first interval and relinearise - 1 others each;
    # the steps' feedback linearises nothing
    assert counts == [counted.settings.horizon, *[counted.settings.relinearise] * 3]


def test_new_weights_after_the_preparation_take_effect_at_the_next_step(nmpc_functions: NmpcFunctions) -> None:
    # The preparation solves the Riccati equation with the weights of its time; new weights set
    # after it must not meet that stale solution. (Its answer would be the wrong minimiser, which
    # only a broken bound would send to the QP: so both steps must find their answer unbounded.)
    heavier = NmpcSettings(Q_x=1.2e5, Q_y=1.2e5, Q_z=1.2e5)
    pose, rate, _ = get_trajectory("circle_osc").evaluate(1.51)
    forces, qp_calls = [], []
    for weights_first in (True, False):
        controller = Nmpc(functions=nmpc_functions)
        nmpc_closed_loop(controller, "circle_osc", 150, prepare=True)  # the last step not prepared yet
        state = controller.memory.states[1].copy()  # the predicted state
        if weights_first:
            controller.set_settings(heavier)
            controller.prepare_next()
        else:
            controller.prepare_next()
            controller.set_settings(heavier)
            assert controller.memory.next.riccati is None
            # and a snapshot keeps the preparation without its Riccati matrices
            controller.restore(json.loads(json.dumps(controller.snapshot())))
        solve_qp = controller.solver.qp.run_qp
        controller.solver.qp.run_qp = lambda qp, nu, solve_qp=solve_qp: qp_calls.append(1) or solve_qp(qp, nu)
        forces.append(controller.step(state, pose[0], rate[0]).force)
    unchanged = Nmpc(functions=nmpc_functions)
    nmpc_closed_loop(unchanged, "circle_osc", 150, prepare=True)
    kept = unchanged.step(unchanged.memory.states[1].copy(), pose[0], rate[0]).force
    assert not qp_calls
    assert np.abs(forces[0] - forces[1]).max() < 1e-9
    assert np.abs(forces[0] - kept).max() > 1e-4  # the new weights changed the forces (by 3.6e-4 N)


@pytest.mark.parametrize("trajectory", ["circle", "circle_osc"])
def test_prepared_and_cold_first_steps_agree_over_the_first_second(
    nmpc_functions: NmpcFunctions, trajectory: str
) -> None:
    # A host that sets the inputs in initialization mode (the NMPC FMU prepares its first step
    # from them) and one that does not. In Gauss-Seidel order the first step's reference is a
    # sample later than the initial one: the prepared step starts from the plan solved for it
    # (the reference extrapolated a sample on). Iterated to convergence it is the cold step's
    # solution; within its budget of one QP it is a sample's work and tracks as well.
    converging = NmpcSettings(first_step_qps=0)
    runs = {
        (qps, prepared): nmpc_closed_loop(
            Nmpc(converging if qps == 0 else None, functions=nmpc_functions), trajectory, 100, prepare=prepared
        )
        for qps in (0, 1)
        for prepared in (True, False)
    }
    for qps, tolerance in ((0, 1e-6), (1, None)):
        prepared, cold = runs[qps, True], runs[qps, False]
        assert np.all(prepared["status"] == STATUS_SOLVED)
        if tolerance is not None:  # the same converged forces (measured: 1e-10)
            assert np.abs(prepared["forces"] - cold["forces"]).max() < tolerance  # N
            assert np.abs(prepared["poses"] - cold["poses"]).max() < tolerance  # m, rad
        else:  # one QP from the prepared plan (measured: 1.8e-2 N, 5.7e-6 m at most)
            assert np.abs(prepared["forces"] - cold["forces"]).max() < 0.05  # N
            assert np.abs(prepared["poses"] - cold["poses"]).max() < 2e-5  # m, rad
            assert abs(prepared["errors"][50:].mean() / cold["errors"][50:].mean() - 1) < 1e-3
    assert np.array_equal(runs[0, False]["forces"], runs[1, False]["forces"])  # a cold step is not bounded


def test_a_prepared_first_step_in_gauss_seidel_order_runs_one_qp(nmpc_functions: NmpcFunctions) -> None:
    state, reference = np.r_[HOME, np.zeros(6)], get_trajectory("circle_osc")
    (pose, rate, _), (ahead, ahead_rate, _) = reference.evaluate(0.0), reference.evaluate(0.01)
    prepared = Nmpc(functions=nmpc_functions)
    prepared.prepare(state, pose[0], rate[0])
    first = prepared.step(state, ahead[0], ahead_rate[0])
    cold = Nmpc(functions=nmpc_functions)
    cold.memory.initial_reference = np.r_[pose[0], rate[0]]
    converged = cold.step(state, ahead[0], ahead_rate[0])
    assert first.iterations == 1 and converged.iterations > 10 and not first.message
    assert np.abs(first.force - converged.force).max() < 0.02  # N (measured 5.3e-3)


def _cold_first_step_in_jacobi_order(
    functions: NmpcFunctions, settings: NmpcSettings | None, state: np.ndarray, pose: np.ndarray, rate: np.ndarray
) -> np.ndarray:
    """The forces of a first step solved cold, told the reference set before it (Jacobi order)."""
    nmpc = Nmpc(settings, functions=functions)
    nmpc.memory.initial_reference = np.r_[pose, rate]  # as a preparation leaves it, without a plan
    return nmpc.step(state, pose, rate).force


def test_first_step_solved_ahead_is_used_for_exactly_its_inputs(nmpc_functions: NmpcFunctions) -> None:
    # In Jacobi order the first step's inputs are the initial ones: the prepared result is
    # returned without a QP, and it is the cold step's result.
    state, (pose, rate, _) = np.r_[HOME, np.zeros(6)], get_trajectory("eight").evaluate(0.0)
    cold = _cold_first_step_in_jacobi_order(nmpc_functions, None, state, pose[0], rate[0])
    prepared = Nmpc(functions=nmpc_functions)
    prepared.prepare(state, pose[0], rate[0])
    qp_calls = []
    solve_qp = prepared.solver.qp.solve
    prepared.solver.qp.solve = lambda *args: qp_calls.append(1) or solve_qp(*args)
    first = prepared.step(state, pose[0], rate[0])
    assert not qp_calls
    assert np.array_equal(first.force, cold) and first.iterations > 1
    prepared.step(state, pose[0], rate[0])
    assert len(qp_calls) == 1  # the next step is an ordinary real-time iteration
    # New settings since the preparation: the first step is solved cold. Other inputs: it runs
    # one QP from the prepared plan, a hair's breadth from the converged one.
    heavier = NmpcSettings(Q_x=1.2e5, Q_y=1.2e5, Q_z=1.2e5)
    for change in ("state", "settings"):
        other = Nmpc(functions=nmpc_functions)
        other.prepare(state, pose[0], rate[0])
        if change == "settings":
            other.set_settings(heavier)
        moved = state + (1e-9 if change == "state" else 0.0)
        settings = heavier if change == "settings" else None
        fresh = _cold_first_step_in_jacobi_order(nmpc_functions, settings, moved, pose[0], rate[0])
        step = other.step(moved, pose[0], rate[0])
        if change == "settings":
            assert np.array_equal(step.force, fresh)
        else:
            assert step.iterations == 1 and np.abs(step.force - fresh).max() < 1e-6


def test_compiled_and_uncompiled_nmpc_give_the_same_forces(nmpc_functions: NmpcFunctions) -> None:
    compiled = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "eight_osc", 20)
    uncompiled = nmpc_closed_loop(Nmpc(functions=NmpcFunctions.build()), "eight_osc", 20)
    assert np.abs(compiled["forces"] - uncompiled["forces"]).max() < 1e-9


def test_compiled_and_uncompiled_nmpc_functions_agree(nmpc_functions: NmpcFunctions) -> None:
    uncompiled = NmpcFunctions.build()
    rng = np.random.default_rng(3)
    p = NmpcProblem(NmpcSettings(), PlatformParameters()).model_vector
    assert np.array_equal(np.asarray(nmpc_functions.model_vector(PlatformParameters().to_vector())).ravel(), p)
    for _ in range(3):
        x = np.r_[HOME + rng.normal(0, 0.01, 6), rng.normal(0, 0.1, 6)]
        u = rng.normal(3.9, 2.0, 6)
        for a, b in zip(uncompiled.stage(x, u, p, H), nmpc_functions.stage(x, u, p, H), strict=True):
            assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)


def test_interval_sensitivities_match_finite_differences_of_the_rk4_interval() -> None:
    functions = NmpcFunctions.build()
    p = functions.model_vector(PlatformParameters().to_vector())
    x = np.r_[HOME + [0.02, -0.01, 0.01, 0.02, -0.01, 0.03], [0.05, 0.03, -0.02, 0.1, 0.0, -0.05]]
    u = np.full(6, 3.9)
    _, a, b = (np.asarray(m) for m in functions.stage(x, u, p, H))
    step = 1e-6
    columns = []
    for j in range(18):
        delta = np.zeros(18)
        delta[j] = step
        plus = functions.stage(x + delta[:12], u + delta[12:], p, H)[0]
        minus = functions.stage(x - delta[:12], u - delta[12:], p, H)[0]
        columns.append((np.asarray(plus) - np.asarray(minus)).ravel() / (2 * step))
    exact = np.array(columns).T
    # Frozen-Jacobian transition: exact to O(h^2). The stiff smoothed-Coulomb terms (h lambda ~ -1)
    # make A and B differ by 2.7e-2 and 3.0e-2 of their largest entries here: an inexact
    # Gauss-Newton Jacobian (the defects use the exact RK4 step).
    assert np.abs(a - exact[:, :12]).max() < 5e-2 * np.abs(exact[:, :12]).max()
    assert np.abs(b - exact[:, 12:]).max() < 5e-2 * np.abs(exact[:, 12:]).max()
    assert np.abs(a - exact[:, :12]).max() > 1e-3 * np.abs(exact[:, :12]).max()
    # RK4's own transition (what a converged first step uses): exact, to the differences' error.
    x_next, a_exact, b_exact = (np.asarray(m) for m in functions.exact_stage(x, u, p, H))
    assert np.array_equal(x_next, np.asarray(functions.stage(x, u, p, H)[0]))
    assert np.abs(a_exact - exact[:, :12]).max() < 1e-8 * np.abs(exact[:, :12]).max()
    assert np.abs(b_exact - exact[:, 12:]).max() < 1e-8 * np.abs(exact[:, 12:]).max()
