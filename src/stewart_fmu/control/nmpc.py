"""Nonlinear model predictive control of the platform (the paper's eqs. 12-17, SPEC.md section 5).

One real-time iteration per sample (a Gauss-Newton SQP step, warm started from the shifted
previous plan):

1. the shooting intervals at the shifted plan, exact end states, two of them relinearised
   (:mod:`stewart_fmu.control.shooting`);
2. the QP of the objective of eq. 15 (:mod:`stewart_fmu.control.nmpc_problem`), the hard
   bounds on ``u`` and ``du`` and the soft bounds of eq. 16, solved in stages
   (:mod:`stewart_fmu.control.staged_qp`).

This module is the controller around them: measurement and reference checks, the reference
preview, the bias, ``u_s``, the terminal weight, and what it keeps between steps
(:class:`~stewart_fmu.control.nmpc_memory.NmpcMemory`). The solver is exchangeable: the IPOPT
baseline (:mod:`stewart_fmu.control.nmpc_baseline`) solves the same problem to convergence.

Offset-free tracking (the default): the prediction model is driven by the forces plus a
leg-force disturbance ``d``, an integrating disturbance model. At each step the error of the
previous step's one-step prediction of this measurement is read as a force, by least squares
through the prediction's sensitivity ``B`` (12x6), and ``disturbance_gain`` of it is added to
``d``: a constant model error or external force is learned until the prediction is right, and
the tracking error it caused goes to zero. ``u_s`` is then the inverse-dynamics force less
``d``. The paper's bias of eqs. 13-14 (the measured pose minus the predicted one, added to every
predicted pose; ``bias_correction``) is the alternative: it shifts the target, not the model,
and leaves a steady error under a constant force.

The reference is previewed from its value and rate (and the rate's change since the last
sample); ``u_s`` is the prediction model's inverse dynamics along the preview; because the
open loop is unstable and the horizon short, the cost of the last node is
``||x_N - x_ref,N||^2_P`` with ``P`` from the discrete Riccati equation of the model linearised
at the reference.

Step order (``input_delay``, ``k`` samples): in a Jacobi engine the forces computed from the
measurement at ``t`` act from ``t + h`` on, and the reference read at ``t`` is the one for
``t``. The prediction then starts from the measured state propagated over the ``k`` forces
already given out (:attr:`NmpcMemory.committed`), and the preview starts ``2 k`` samples after
the reference read.

Timing convention: with ``input_delay`` 0 the reference given to :meth:`Nmpc.step` is the
target of the first predicted node, one sample after the measured state (what a Gauss-Seidel
master delivers when the trajectory steps before the controller).

Phases: :meth:`Nmpc.step` is the feedback phase, from the measurement to the forces (the first
interval linearised from the measured state, ``u_s``, the Riccati equation's first stage and
the recursion's vectors, the bound checks). :meth:`Nmpc.prepare_next`, called once the forces
are out, is the preparation phase: the next step's work that needs no measurement (the shifted
plan, the other intervals' end states and sensitivities, the leg lengths at the predicted
nodes, the Riccati equation over the other stages). A step that finds it not done does it
first, with the same numbers.

First step: with no plan to start from, a first step (after a reset, too) starts cold and
iterates the SQP step, every interval linearised exactly, until the plan converges
(:meth:`RealTimeIteration.solve_converged`): its forces are the problem's solution and depend on
its inputs alone, so every host gets the same ones whatever it did before. That costs tens of
ordinary steps; :meth:`Nmpc.prepare`, given the initial state and reference before the first
measurement is due (the NMPC FMU calls it when it leaves initialization mode), does it ahead,
and a first step with exactly those inputs then returns its result at once.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.leg_measurement import LegMeasurement
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import BOUNDS, COST_TERMS, FORCE_CHANGES, Bound, CostTerm, NmpcProblem
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.riccati import solve_dare
from stewart_fmu.control.rti import NmpcSolver, RealTimeIteration
from stewart_fmu.control.staged_qp import QpAnswer
from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.names import POSE_NAMES, RATE_NAMES, RATE_UNITS

STATUS_SOLVED = 0
STATUS_FALLBACK = 1
"""The QP failed: the shifted previous plan was applied."""

_REFERENCE_NAMES = tuple(f"{name}_ref" for name in (*POSE_NAMES, *RATE_NAMES))
MAX_REFERENCE_RATE = 10.0
"""Largest reference rate accepted (m/s, rad/s): far above any reachable motion of the platform."""

SolverFactory = Callable[[NmpcFunctions, NmpcProblem], NmpcSolver]
"""Makes a solver of a problem (per setting): :class:`RealTimeIteration` by default."""


@dataclass(frozen=True)
class NmpcStep:
    """What one control step produced.

    Attributes
    ----------
    force : numpy.ndarray
        Leg forces to apply over the next sample (N).
    status : int
        ``STATUS_SOLVED`` (0) or ``STATUS_FALLBACK`` (1).
    solve_time : float
        Wall time of the feedback phase, from the call to the force (s); it includes the
        preparation when the caller left that to the step (see :meth:`Nmpc.prepare_next`).
    message : str
        Why the QP failed, or why a first step's plan is not converged (empty otherwise).
    iterations : int
        QPs solved: 1, but for a first step, iterated until its plan converged.

    """

    force: np.ndarray
    status: int
    solve_time: float
    message: str = ""
    iterations: int = 1


@dataclass(frozen=True)
class PreparedStep:
    """A first step solved ahead by :meth:`Nmpc.prepare`: its inputs, the memory it left, its result."""

    inputs: np.ndarray
    """The measured state and the reference pose and rate it was solved for (24)."""
    memory: NmpcMemory
    result: NmpcStep

    def answers(self, measured: np.ndarray, reference: np.ndarray) -> bool:
        """Whether a first step given ``measured`` (12) and ``reference`` (12) is this one."""
        return bool(np.array_equal(self.inputs, np.concatenate([measured, reference])))


class Nmpc:
    """The NMPC controller: measured state and reference in, leg forces out.

    Parameters
    ----------
    settings : NmpcSettings, optional
        Weights, bounds, horizon (SPEC.md defaults when omitted).
    params : PlatformParameters, optional
        Parameters of the prediction model (independent of the plant's).
    functions : NmpcFunctions, optional
        The prediction model's functions, for example loaded compiled; built when omitted.
    solver : callable, optional
        Makes the solver of the problem, ``solver(functions, problem)``; the real-time
        iteration by default (the IPOPT baseline is another).
    cost_terms, bounds : tuple, optional
        The problem's declaration (:mod:`~stewart_fmu.control.nmpc_problem`): eqs. 15-17 by
        default; another adds or drops a term or a bound (its Riccati stages are then built
        uncompiled).

    Attributes
    ----------
    memory : NmpcMemory
        Everything kept from one step to the next.

    """

    def __init__(
        self,
        settings: NmpcSettings | None = None,
        params: PlatformParameters | None = None,
        functions: NmpcFunctions | None = None,
        solver: SolverFactory = RealTimeIteration,
        cost_terms: tuple[CostTerm, ...] = COST_TERMS,
        bounds: tuple[Bound, ...] = BOUNDS,
    ) -> None:
        self.functions = functions or NmpcFunctions.build()
        self._make_solver = solver
        self._legs_one = BufferedFunction(self.functions.legs)
        self._stage_one = BufferedFunction(self.functions.stage)
        self._leg_measurement = LegMeasurement(self.functions.legs)
        self.memory = NmpcMemory()
        self._prepared: PreparedStep | None = None
        self._build(NmpcProblem(settings or NmpcSettings(), params or PlatformParameters(), cost_terms, bounds))
        self.reset()

    # -- configuration -----------------------------------------------------------------
    @property
    def settings(self) -> NmpcSettings:
        """Weights, bounds and horizon."""
        return self.problem.settings

    @property
    def params(self) -> PlatformParameters:
        """The prediction model's parameters."""
        return self.problem.params

    @property
    def p(self) -> np.ndarray:
        """The prediction model's parameter vector."""
        return self.problem.p

    def _build(self, problem: NmpcProblem) -> None:
        """The solver and the inverse dynamics along the preview, for a (new) setting."""
        self.problem = problem
        self.solver = self._make_solver(self.functions, problem)
        self._hold_map = BufferedFunction(self.functions.hold.map(problem.settings.horizon))
        self.memory.terminal_weight = None

    def set_parameters(self, params: PlatformParameters) -> None:
        """Change the prediction model's parameters (takes effect at the next step)."""
        self.problem = self.solver.problem = dataclasses.replace(self.problem, params=params)
        self._prepared = None
        self.memory.terminal_weight = None
        self.memory.forget_models()

    def set_settings(self, settings: NmpcSettings) -> None:
        """Change weights, bounds or horizon (a new horizon or input delay restarts from a cold plan).

        A new sample time relinearises every interval at the next step.
        """
        # The plan's length and the committed forces' count are the horizon and the delay.
        restart = (settings.horizon, settings.input_delay) != (self.settings.horizon, self.settings.input_delay)
        sample_time_changed = settings.sample_time != self.settings.sample_time
        self._build(dataclasses.replace(self.problem, settings=settings))
        self._prepared = None
        if restart:
            self.reset()
        elif sample_time_changed:
            self.memory.forget_models()
        elif self.memory.next is not None:  # the prepared Riccati matrices used the old weights
            self.memory.next.forget_riccati()

    def reset(self) -> None:
        """Forget the plan, bias, disturbance, previous samples, terminal weight and preparation (a cold start next)."""
        self.memory = NmpcMemory(committed=np.zeros((self.settings.input_delay, 6)))
        self._prepared = None

    # -- state -----------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The whole internal state as plain data: plan, predicted states, bias, warm start, preparation."""
        return self.memory.snapshot()

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot` (taken with the same horizon)."""
        self.memory = NmpcMemory.from_snapshot(snapshot, self.settings.horizon)
        self._prepared = None

    # -- the control step --------------------------------------------------------------
    def step(self, state: object, pose_ref: object, rate_ref: object, step_size: float | None = None) -> NmpcStep:
        """The feedback phase: the forces for the next sample, from the measurement.

        Call :meth:`prepare_next` after it (once the forces are applied) to do the next step's
        work that needs no measurement; a step that finds it not done does it first.

        Parameters
        ----------
        state : array_like
            Measured ``[q; q']`` (m, rad, m/s, rad/s).
        pose_ref, rate_ref : array_like
            Reference pose (m, rad) and its rate (m/s, rad/s) at the first predicted node.
        step_size : float, optional
            The host's step (s); it must be the prediction's ``sample_time``.

        Raises
        ------
        ParameterError
            An input is NaN or infinite, the reference is unreachable (a leg outside its stroke)
            or too fast, or the step is not the sample time.

        """
        start = time.perf_counter()
        measured = check_finite((*POSE_NAMES, *RATE_NAMES), state)
        reference = check_finite(_REFERENCE_NAMES, np.concatenate([np.ravel(pose_ref), np.ravel(rate_ref)]))
        s = self.settings
        h = s.sample_time
        if step_size is not None and abs(check_step_size(step_size) - h) > 1e-9 * h:
            raise ParameterError(
                f"step size = {step_size:g} s differs from the NMPC's sample_time = {h:g} s; "
                "step it at its sample time (or set sample_time)"
            )
        self._check_reference(reference)
        prepared, self._prepared = self._prepared, None
        if prepared is not None and prepared.answers(measured, reference):
            self.memory = prepared.memory
            return dataclasses.replace(prepared.result, solve_time=time.perf_counter() - start)
        self.solver.prepare_next(self.memory)  # when the caller did not (before learning, as if it had)
        self._learn(measured)
        x0 = self._propagate(measured)
        memory = self.memory
        # A first step starts cold and is solved to convergence: its forces are the problem's,
        # and depend on its inputs alone (not on a preparation or its guess).
        first = memory.previous_force is None
        pose_preview, rate_preview, acceleration_preview = self._preview(reference)
        hold = self._hold(pose_preview, rate_preview, acceleration_preview)
        own_hold = hold - memory.disturbance  # u_s: what the controller adds to the disturbance
        intervals = self.solver.intervals(memory, x0, own_hold)
        if memory.terminal_weight is None:  # once per run (the linearisation at rest tracks worse)
            memory.terminal_weight = self._riccati(pose_preview[-1], rate_preview[-1], hold[-1])
        target = np.hstack([pose_preview - memory.bias, rate_preview])  # the pose less the bias

        # Non-finite intermediate numbers (a diverging prediction) fail the bound checks and then
        # the QP, which reports them; numpy's warnings would only repeat that on the host's stderr.
        with np.errstate(invalid="ignore", over="ignore"):
            solve = self.solver.solve_converged if first else self.solver.solve
            answer = solve(memory, x0, intervals, target, own_hold)
        force, status, message = self._apply(x0, answer, intervals.plan, intervals.states)
        if s.input_delay:  # the force waits behind the committed ones
            memory.committed = np.vstack([memory.committed[1:], force[None, :]])
        else:  # the force is in effect at once: it makes the next measurement
            self._expect(x0, force, answer)
        memory.previous_force = force
        return NmpcStep(
            force=force,
            status=status,
            solve_time=time.perf_counter() - start,
            message=message,
            iterations=answer.iterations,
        )

    def state_from_legs(self, lengths: object, rates: object) -> np.ndarray:
        """The measured ``[q; q']`` from leg lengths (m) and rates (m/s), by forward kinematics.

        Newton's method starts from the pose predicted for this measurement (home before any
        prediction); see
        :class:`~stewart_fmu.control.leg_measurement.LegMeasurement`.

        Raises
        ------
        ParameterError
            A measurement is not finite, or forward kinematics finds no pose near the guess.

        """
        memory = self.memory
        guess = None if memory.predicted_state is None else memory.predicted_state[:6]
        return self._leg_measurement.state(lengths, rates, self.p, guess)

    def _learn(self, measured: np.ndarray) -> None:
        """The bias and the disturbance estimate from the error of the last one-step prediction."""
        s, memory = self.settings, self.memory
        memory.bias = np.zeros(6)
        if memory.predicted_state is None:
            return
        error = measured - memory.predicted_state
        if s.bias_correction:
            memory.bias = error[:6]
        if s.offset_free:
            inverse = memory.predicted_inverse
            if inverse is None:  # (the preparation makes it when the caller runs it)
                inverse = np.linalg.pinv(memory.predicted_sensitivity)
            as_force = inverse @ error  # least squares: the constant force that explains the error best
            low, high = self.problem.force_range
            limit = high - low  # no estimate beyond what the actuators could cancel
            estimate = np.clip(memory.disturbance + s.disturbance_gain * as_force, -limit, limit)
            self.solver.disturbance_changed(memory, estimate - memory.disturbance)
            memory.disturbance = estimate

    def _propagate(self, measured: np.ndarray) -> np.ndarray:
        """The state when the next force takes effect: the measured one after the committed forces.

        The first of them also makes the next measurement, whose prediction is kept.
        """
        memory = self.memory
        state = measured
        for k, force in enumerate(memory.committed):
            state, sensitivity = self._one_interval(state, force)
            if k == 0:
                memory.predicted_state, memory.predicted_sensitivity = state, sensitivity
                memory.predicted_inverse = None
        return state

    def _expect(self, x0: np.ndarray, force: np.ndarray, answer: QpAnswer) -> None:
        """Keep the prediction of the next measurement, ``x0`` with ``force`` applied (no delay)."""
        memory = self.memory
        if answer.forces is not None and memory.model_b is not None:  # the QP's, linearised at the plan
            memory.predicted_state, memory.predicted_sensitivity = answer.predicted[0], memory.model_b[0].copy()
        else:
            memory.predicted_state, memory.predicted_sensitivity = self._one_interval(x0, force)
        memory.predicted_inverse = None

    def _one_interval(self, state: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model over one sample from ``state`` with ``force`` and the disturbance: end state and ``B``."""
        stage = self._stage_one
        stage.inputs[0][:, 0] = state
        stage.inputs[1][:, 0] = force + self.memory.disturbance
        stage.inputs[2][:, 0] = self.p
        stage.inputs[3][:] = self.settings.sample_time
        stage()
        return stage.outputs[0][:, 0].copy(), stage.outputs[2].copy()

    def prepare_next(self) -> float:
        """The preparation phase: the next step's work that needs no measurement.

        The plan is shifted by one sample; every interval but the first gets its end state
        (RK4) and ``relinearise - 1`` of them, in turn, fresh transition matrices; the leg
        lengths and their Jacobians at the predicted nodes are evaluated, and the Riccati
        equation solved over every stage but the first. The next :meth:`step` then only
        linearises the first interval, from its measured state, and solves. Calling it again,
        or before any step, does nothing.

        Returns
        -------
        float
            Its wall time (s).

        """
        start = time.perf_counter()
        memory = self.memory
        self.solver.prepare_next(memory)
        if memory.predicted_sensitivity is not None and memory.predicted_inverse is None:
            memory.predicted_inverse = np.linalg.pinv(memory.predicted_sensitivity)
        return time.perf_counter() - start

    def prepare(self, state: object, pose_ref: object, rate_ref: object) -> None:
        """Solve the first step ahead, for the state and reference expected at the first step.

        A first step costs many ordinary ones: it starts cold and is iterated to convergence.
        This runs it now on ``state`` and the reference and keeps its forces and the memory it
        leaves; a first :meth:`step` given exactly these inputs (and no new settings or
        parameters in between) returns them at once, any other starts cold: the same forces
        either way. Call it before the first step, for example with the initial values when
        leaving initialization; once the controller has stepped it does nothing.

        Parameters
        ----------
        state : array_like
            Expected ``[q; q']`` at the first step (m, rad, m/s, rad/s).
        pose_ref, rate_ref : array_like
            Expected reference pose (m, rad) and rate (m/s, rad/s).

        Raises
        ------
        ParameterError
            An input is NaN or infinite, or the reference is unreachable or too fast.

        """
        if self.memory.previous_force is not None:
            return
        self.reset()
        result = self.step(state, pose_ref, rate_ref)
        inputs = np.concatenate([np.ravel(state), np.ravel(pose_ref), np.ravel(rate_ref)]).astype(float)
        memory = self.memory
        self.reset()
        self._prepared = PreparedStep(inputs, memory, result)

    def _check_reference(self, reference: np.ndarray) -> None:
        """Reject reference rates beyond :data:`MAX_REFERENCE_RATE` and unreachable reference poses."""
        fast = np.flatnonzero(np.abs(reference[6:]) > MAX_REFERENCE_RATE)
        if fast.size:
            i = int(fast[0])
            unit = RATE_UNITS[i]
            raise ParameterError(
                f"{_REFERENCE_NAMES[6 + i]} = {reference[6 + i]:g} {unit} is out of range; "
                f"allowed range [-{MAX_REFERENCE_RATE:g}, {MAX_REFERENCE_RATE:g}] {unit}"
            )
        legs = self._legs_one
        legs.inputs[0][:6, 0] = reference[:6]
        legs.inputs[1][:, 0] = self.p
        legs()
        lengths = legs.outputs[0][:, 0]
        low, high = self.params.L_min, self.params.L_max
        outside = np.flatnonzero(~((lengths >= low) & (lengths <= high)))
        if outside.size:
            i = int(outside[0])
            pose = ", ".join(f"{v:.4g}" for v in reference[:6])
            raise ParameterError(
                f"the reference pose (x_ref .. yaw_ref = [{pose}]) is outside the "
                f"workspace: leg {i + 1} would be {lengths[i]:.4g} m long; allowed stroke [{low:g}, {high:g}] m"
            )

    def _preview(self, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference pose, rate and acceleration (N, 6 each) at nodes 1..N, extrapolated in time.

        From the reference's pose and rate (``reference``, 12) and the rate's change over the
        last sample (the acceleration), which it keeps. With ``input_delay`` the preview starts
        ``2 input_delay`` samples ahead, and it is a cubic: the jerk (the acceleration's change)
        moves the acceleration, which belongs half a sample back, to now. Without a delay the
        quadratic tracks better (docs/design.md).
        """
        s, memory = self.settings, self.memory
        h = s.sample_time
        pose, rate = reference[:6], reference[6:]
        acceleration, jerk = np.zeros(6), np.zeros(6)
        if memory.previous_rate_ref is not None:
            acceleration = (rate - memory.previous_rate_ref) / h
            if memory.previous_acceleration_ref is not None and s.input_delay:
                jerk = (acceleration - memory.previous_acceleration_ref) / h
            memory.previous_acceleration_ref = acceleration
        memory.previous_rate_ref = rate
        acceleration = acceleration + 0.5 * h * jerk
        ahead = s.sample_time * (np.arange(s.horizon) + 2 * s.input_delay)[:, None]
        return (
            pose + ahead * rate + ahead**2 / 2 * acceleration + ahead**3 / 6 * jerk,
            rate + ahead * acceleration + ahead**2 / 2 * jerk,
            acceleration + ahead * jerk,
        )

    def _hold(self, pose_preview: np.ndarray, rate_preview: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Forces (N, 6) along the preview from the prediction model's inverse dynamics (``u_s``)."""
        hold_map = self._hold_map
        hold_map.inputs[0][:] = pose_preview.T
        hold_map.inputs[1][:] = rate_preview.T
        hold_map.inputs[2][:] = acceleration.T
        hold_map.inputs[3][:] = self.p[:, None]
        hold_map()
        return hold_map.outputs[0].T.copy()

    def _riccati(self, pose: np.ndarray, rate: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Terminal weight ``P`` from the discrete Riccati equation at the reference.

        Falls back to the stage weight on the pose where the equation has no stabilising
        solution (for example a prediction model that no force can control).
        """
        s = self.settings
        state_weight = self.problem.state_weight.copy()
        if not s.terminal_cost:
            return state_weight
        _, a, b = self.functions.stage(np.concatenate([pose, rate]), force, self.p, s.sample_time)
        try:
            return solve_dare(np.asarray(a), np.asarray(b), state_weight, self.problem.force_weight)
        except np.linalg.LinAlgError:
            return state_weight

    def _apply(
        self, x0: np.ndarray, answer: QpAnswer, plan: np.ndarray, states: np.ndarray
    ) -> tuple[np.ndarray, int, str]:
        """Keep a solved plan and its predicted states (the first force is the output), or fall back."""
        memory = self.memory
        if answer.forces is not None:
            memory.plan = answer.forces.reshape(self.settings.horizon, 6)
            memory.states = np.vstack([x0[None, :], answer.predicted])
            return memory.plan[0].copy(), STATUS_SOLVED, answer.message
        # Apply the shifted previous plan (clipped to the bounds) and keep it as the plan. Where
        # that plan is not finite (no plan yet and unusable data), hold the previous force (zero
        # before the first one): the output is always a finite force within the bounds.
        previous = memory.previous_force if memory.previous_force is not None else np.zeros(6)
        force = plan[0] if np.all(np.isfinite(plan[0])) else previous
        force = np.clip(force, *self.problem.force_range)
        change = self.problem.hard_range(FORCE_CHANGES)
        if memory.previous_force is not None and change is not None:
            force = np.clip(force, memory.previous_force + change[0], memory.previous_force + change[1])
        memory.plan, memory.states = plan, states
        return force, STATUS_FALLBACK, f"{answer.message}: applied the shifted previous plan"
