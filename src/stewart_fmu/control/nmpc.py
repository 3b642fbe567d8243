"""Nonlinear model predictive control of the platform (the paper's eqs. 12-17, docs/contract.md section 5).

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
leg-force disturbance ``d``. A Kalman filter on the prediction model
(:mod:`~stewart_fmu.control.kalman`) estimates the state, ``d`` and its rate from each
measurement, so a constant model error or external force is learned until the prediction is
right, a changing one is followed, and sensor noise (as much as the ``noise_*`` settings say)
is filtered. ``u_s`` is then the inverse-dynamics force less ``d``. The paper's bias of eqs.
13-14 (the measured pose minus the predicted one, added to every predicted pose;
``bias_correction``) is the alternative: it shifts the target, not the model, and leaves a
steady error under a constant force.

The reference is previewed from its value and rate (and the rate's change since the last
sample); ``u_s`` is the prediction model's inverse dynamics along the preview; because the
open loop is unstable and the horizon short, the cost of the last node is
``||x_N - x_ref,N||^2_P`` with ``P`` from the discrete Riccati equation of the model linearised
at the reference.

Loop delay (``input_delay``; ``-1``, the default, finds it: :mod:`~stewart_fmu.control.loop_delay`):
``d`` samples from a measurement's instant to when the forces computed from it take effect,
the actuation's (a sample in a Jacobi engine) plus the measurement's (a sensor's). The
prediction starts from the estimated state propagated over the last ``d`` forces given out
(:attr:`NmpcMemory.forces_out`). The reference read at a step is for the next sample in
Gauss-Seidel order and for this one in Jacobi order, where the forces are a sample late, too:
the preview then starts :meth:`Nmpc.reference_lead` (2) samples ahead. Which of the two the host
does shows at the first step: a reference still the one set in initialization is late.

Timing convention: with no delay the reference given to :meth:`Nmpc.step` is the target of the
first predicted node, one sample after the measured state (what a Gauss-Seidel master delivers
when the trajectory steps before the controller).

Phases: :meth:`Nmpc.step` is the feedback phase, from the measurement to the forces (the
filter's update, ``u_s``, the Riccati equation's first stage and the recursion's vectors, the
bound checks). :meth:`Nmpc.prepare_next`, called once the forces are out, is the preparation
phase: the next step's work that needs no measurement (the shifted plan, the intervals' end
states, fresh sensitivities for the first, at the state predicted for the next measurement,
and for others in turn, the leg lengths at the predicted nodes, the Riccati equation over the
other stages, the filter's gain, each delay hypothesis's prediction). A step that finds it
not done does it first, with the same numbers.

First step: with no plan to start from, a first step (after a reset, too) starts cold and
iterates the SQP step, every interval linearised exactly, until the plan converges
(:meth:`RealTimeIteration.solve_converged`): its forces are the problem's solution and depend on
its inputs alone. That costs tens of ordinary steps; :meth:`Nmpc.prepare`, given the initial
state and reference before the first measurement is due (the NMPC FMU calls it when it leaves
initialization mode), does it ahead for both step orders: a first step with exactly the inputs
of Jacobi order then returns its result at once, and any other (Gauss-Seidel order's reference
is a sample on) starts its iteration from the plan prepared for its order, within the
``first_step_qps`` budget (one QP by default: a sample's time, and then the real-time iteration
goes on converging as it does every step).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stewart_fmu.control import kalman
from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.leg_measurement import LegMeasurement
from stewart_fmu.control.loop_delay import HYPOTHESES, LoopDelaySearch, search_settled
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import BOUNDS, COST_TERMS, FORCE_CHANGES, Bound, CostTerm, NmpcProblem
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.riccati import solve_dare
from stewart_fmu.control.rti import MAX_ITERATIONS, Guess, NmpcSolver, RealTimeIteration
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

FORCES_KEPT = 11
"""Forces given out that the controller keeps: enough for the largest fixed ``input_delay`` (10)."""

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
    guesses: dict[int, Guess] = dataclasses.field(default_factory=dict)
    """By the reference's lag (1: Jacobi order, 0: Gauss-Seidel), the plan and states a first step
    with other inputs starts from."""

    def answers(self, measured: np.ndarray, reference: np.ndarray) -> bool:
        """Whether a first step given ``measured`` (12) and ``reference`` (12) is this one."""
        return bool(np.array_equal(self.inputs, np.concatenate([measured, reference])))


class Nmpc:
    """The NMPC controller: measured state and reference in, leg forces out.

    Parameters
    ----------
    settings : NmpcSettings, optional
        Weights, bounds, horizon (the defaults of docs/contract.md when omitted).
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
        self._interval_one = BufferedFunction(self.functions.interval)
        self._leg_measurement = LegMeasurement(self.functions.legs)
        self._delay_search = LoopDelaySearch(self.functions.interval.map(HYPOTHESES))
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

    def _build(self, problem: NmpcProblem) -> None:
        """The solver and the inverse dynamics along the preview, for a (new) setting."""
        self.problem = problem
        self.solver = self._make_solver(self.functions, problem)
        self._hold_map = BufferedFunction(self.functions.hold.map(problem.settings.horizon))
        self._process_noise = kalman.process_noise(problem.settings)
        self._delay_search.differenced = kalman.measured_rows(problem.settings) != kalman.STATE
        self.memory.terminal_weight = None
        self.memory.gain = None  # (the next measurement's gain is made again, with these settings)

    def set_parameters(self, params: PlatformParameters) -> None:
        """Change the prediction model's parameters (takes effect at the next step)."""
        self.problem = self.solver.problem = dataclasses.replace(self.problem, params=params)
        self._prepared = None
        self.memory.terminal_weight = None
        self.memory.forget_models()

    def set_settings(self, settings: NmpcSettings) -> None:
        """Change weights, bounds or horizon (a new horizon restarts from a cold plan).

        A new sample time or input delay relinearises every interval at the next step.
        """
        restart = settings.horizon != self.settings.horizon  # (the plan's length)
        relinearise = (settings.sample_time, settings.input_delay) != (
            self.settings.sample_time,
            self.settings.input_delay,
        )
        self._build(dataclasses.replace(self.problem, settings=settings))
        self._prepared = None
        if restart:
            self.reset()
        elif relinearise:
            self.memory.forget_models()
            if settings.input_delay >= 0 and self.memory.previous_force is not None:
                self.memory.loop_delay = np.array(settings.input_delay)
        elif self.memory.next is not None:  # the prepared Riccati matrices used the old weights
            self.memory.next.forget_riccati()

    def reset(self) -> None:
        """Forget the plan, estimates, loop delay, past samples, terminal weight, preparation (a cold start next)."""
        self.memory = NmpcMemory()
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
        return self._step(state, pose_ref, rate_ref, step_size)

    def _step(
        self,
        state: object,
        pose_ref: object,
        rate_ref: object,
        step_size: float | None = None,
        warm: Guess | None = None,
    ) -> NmpcStep:
        """:meth:`step`; a first step given ``warm`` starts from that plan and is solved to convergence."""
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
        self._prepare_next()  # when the caller did not (before learning, as if it had)
        memory = self.memory
        # A first step starts from the plan prepared for its step order within its budget, or
        # cold and solved to convergence: then its forces are the problem's, its inputs' alone.
        first, guess = memory.previous_force is None, None
        if first:
            self._begin(reference)
            if warm is not None:
                guess = warm
            elif prepared is not None:
                guess = prepared.guesses.get(int(memory.reference_lag))
        self._learn(measured)
        x0 = self._propagate()
        pose_preview, rate_preview, acceleration_preview = self._preview(reference)
        hold = self._hold(pose_preview, rate_preview, acceleration_preview)
        own_hold = hold - memory.disturbance  # u_s: what the controller adds to the disturbance
        intervals = self.solver.intervals(memory, x0, own_hold, guess)
        if memory.terminal_weight is None:  # once per run (the linearisation at rest tracks worse)
            memory.terminal_weight = self._riccati(pose_preview[-1], rate_preview[-1], hold[-1])
        target = np.hstack([pose_preview - memory.bias, rate_preview])  # the pose less the bias

        # Non-finite intermediate numbers (a diverging prediction) fail the bound checks and then
        # the QP, which reports them; numpy's warnings would only repeat that on the host's stderr.
        with np.errstate(invalid="ignore", over="ignore"):
            if first:  # from a plan solved ahead within the sample's budget, else cold to convergence
                budget = (s.first_step_qps if guess is not None and warm is None else 0) or MAX_ITERATIONS
                answer = self.solver.solve_converged(memory, x0, intervals, target, own_hold, budget)
            else:
                answer = self.solver.solve(memory, x0, intervals, target, own_hold)
        force, status, message = self._apply(x0, answer, intervals.plan, intervals.states)
        if not int(memory.loop_delay):  # the force is in effect at once: it makes the next measurement
            self._expect(x0, force, answer)
        memory.forces_out = np.vstack([memory.forces_out[1:], force[None, :]])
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
        return self._leg_measurement.state(lengths, rates, self.problem.model_vector, guess)

    def _begin(self, reference: np.ndarray) -> None:
        """A run's first step: the reference's lag, the loop delay to start from, no forces given out yet.

        The reference is late by a sample when it is still the one set before the first step
        (in initialization): the host steps the trajectory and the controller together, as in
        Jacobi order, whose actuation is then a sample late, too; the search starts there.
        """
        memory, s = self.memory, self.settings
        initial = memory.initial_reference
        lag = int(initial is not None and np.array_equal(initial, reference))
        memory.reference_lag = np.array(lag)
        memory.loop_delay = np.array(s.input_delay if s.input_delay >= 0 else lag)
        memory.forces_out = np.zeros((FORCES_KEPT, 6))
        self._delay_search.start(memory, int(memory.loop_delay))

    def _learn(self, measured: np.ndarray) -> None:
        """The estimates from this measurement: the Kalman filter's, the bias, the loop delay.

        A measurement bit for bit the last one is stale, not new (a sensor's delay line that
        has not filled yet repeats its first; a noiseless platform never stands that still): it
        is taken as the state but teaches neither the filter's disturbance nor the delay search.
        """
        s, memory = self.settings, self.memory
        h = s.sample_time
        prior = memory.predicted_state
        stale = memory.measured is not None and np.array_equal(measured, memory.measured)
        memory.bias = np.zeros(6)
        if prior is not None and s.bias_correction:
            memory.bias = (measured - prior)[:6]
        low, high = self.problem.force_range
        limit = high - low  # no estimate beyond what the actuators could cancel
        if not s.offset_free:
            memory.estimate = np.concatenate([measured, np.zeros(12)])
        elif prior is None or memory.estimate is None or memory.gain is None:  # the first measurement
            memory.estimate = np.concatenate([measured, np.zeros(12)])
            memory.covariance = kalman.initial_covariance(s)
        elif stale:
            memory.estimate[kalman.STATE] = measured
        else:
            last = memory.estimate
            before = np.concatenate([prior, last[kalman.DISTURBANCE] + h * last[kalman.RATE], last[kalman.RATE]])
            estimate = kalman.update(before, memory.gain, measured)
            estimate[kalman.DISTURBANCE] = np.clip(estimate[kalman.DISTURBANCE], -limit, limit)
            memory.estimate = estimate
        memory.gain = None  # (taken in: the preparation makes the next one)
        if not stale and self._delay_search.learn(memory, measured, limit, h) and s.input_delay < 0:
            self._change_delay(int(memory.delay_found))
        memory.hypothesis_predictions = None
        memory.measured = measured
        estimate = memory.estimate
        ahead = estimate[kalman.DISTURBANCE] + int(memory.loop_delay) * h * estimate[kalman.RATE]
        disturbance = np.clip(ahead, -limit, limit)  # from when the next force takes effect on
        self.solver.disturbance_changed(memory, disturbance - memory.disturbance)
        memory.disturbance = disturbance

    def _change_delay(self, delay: int) -> None:
        """Predict with another loop delay from now on, its hypothesis's disturbance estimate taken over."""
        memory = self.memory
        memory.loop_delay = np.array(delay)
        memory.forget_models()  # (the intervals start from another state)
        if self.settings.offset_free and memory.hypothesis_disturbances is not None:
            memory.estimate[kalman.DISTURBANCE] = memory.hypothesis_disturbances[delay]
            memory.estimate[kalman.RATE] = 0.0

    def _propagate(self) -> np.ndarray:
        """The state when the next force takes effect: the estimated one after the forces still in the loop.

        The first of them also makes the next measurement, whose prediction is kept; its
        derivatives are the preparation's (:meth:`_prepare_next`), so the feedback integrates
        end states alone.
        """
        memory, h = self.memory, self.settings.sample_time
        estimate = memory.estimate
        state = estimate[kalman.STATE]
        delay = int(memory.loop_delay)
        for k, force in enumerate(memory.forces_out[len(memory.forces_out) - delay :]):
            disturbance = estimate[kalman.DISTURBANCE] + k * h * estimate[kalman.RATE]
            if k == 0:
                memory.predicted_from = np.concatenate([state, force, disturbance])
            state = self._interval_end(state, force, disturbance)
            if k == 0:
                memory.predicted_state = state
                memory.predicted_inverse = None
        return state

    def _expect(self, x0: np.ndarray, force: np.ndarray, answer: QpAnswer) -> None:
        """Keep the prediction of the next measurement, ``x0`` with ``force`` applied (no delay)."""
        memory = self.memory
        if answer.forces is not None and memory.model_b is not None:  # the QP's, linearised at the plan
            memory.predicted_state = answer.predicted[0]
            memory.predicted_transition, memory.predicted_sensitivity = (
                memory.model_a[0].copy(),
                memory.model_b[0].copy(),
            )
        else:
            memory.predicted_state, memory.predicted_transition, memory.predicted_sensitivity = self._one_interval(
                x0, force, memory.disturbance
            )
        memory.predicted_from = None
        memory.predicted_inverse = None

    def _one_interval(
        self, state: np.ndarray, force: np.ndarray, disturbance: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The model over one sample from ``state`` with ``force`` plus ``disturbance``: end state, ``A``, ``B``."""
        end, a, b = self._over_one_sample(self._stage_one, state, force, disturbance)
        return end[:, 0].copy(), a.copy(), b.copy()

    def _interval_end(self, state: np.ndarray, force: np.ndarray, disturbance: np.ndarray) -> np.ndarray:
        """The model's state after one sample from ``state`` with ``force`` plus ``disturbance`` (no derivatives)."""
        return self._over_one_sample(self._interval_one, state, force, disturbance)[0][:, 0].copy()

    def _over_one_sample(
        self, function: BufferedFunction, state: np.ndarray, force: np.ndarray, disturbance: np.ndarray
    ) -> list[np.ndarray]:
        """Call a one-interval function ``(x, u, m, h)`` of the prediction model; its output buffers."""
        function.inputs[0][:, 0] = state
        function.inputs[1][:, 0] = force + disturbance
        function.inputs[2][:, 0] = self.problem.model_vector
        function.inputs[3][:] = self.settings.sample_time
        function()
        return function.outputs

    def prepare_next(self) -> float:
        """The preparation phase: the next step's work that needs no measurement.

        The plan is shifted by one sample; every interval gets its end state (RK4), and the
        first (at the state predicted for the next measurement) and ``relinearise - 1``
        others, in turn, fresh transition matrices; the leg lengths and their Jacobians at the
        predicted nodes are evaluated, and the Riccati equation solved over every stage but the
        first. The Kalman filter's gain for the next measurement (with, in a delayed loop, the
        derivatives of its prediction) and, until the loop delay is kept for the run, each
        loop-delay hypothesis's prediction of it are made. The next :meth:`step` then
        linearises nothing: it filters, previews and solves. Calling it again, or before any
        step, does nothing.

        Returns
        -------
        float
            Its wall time (s).

        """
        start = time.perf_counter()
        self._prepare_next()
        return time.perf_counter() - start

    def _prepare_next(self) -> None:
        """:meth:`prepare_next`'s work (each part is skipped when it is done already)."""
        memory, s = self.memory, self.settings
        self.solver.prepare_next(memory)
        if memory.predicted_from is not None:  # a delayed loop's prediction: its derivatives
            start = memory.predicted_from
            _, memory.predicted_transition, memory.predicted_sensitivity = self._one_interval(
                start[:12], start[12:18], start[18:]
            )
            memory.predicted_from = None
        searching = not search_settled(memory)  # (the inverse is the search's alone)
        if searching and memory.predicted_sensitivity is not None and memory.predicted_inverse is None:
            measured = self._delay_search.measured_sensitivity(memory.predicted_sensitivity)
            memory.predicted_inverse = np.linalg.pinv(measured)
        ready = memory.covariance is not None and memory.predicted_transition is not None
        if s.offset_free and memory.gain is None and ready:
            transition = kalman.transition(memory.predicted_transition, memory.predicted_sensitivity, s.sample_time)
            noise = kalman.measurement_noise(s, self._leg_jacobian(memory.predicted_state) if s.legs_only else None)
            memory.gain, memory.covariance = kalman.prepare_update(
                memory.covariance, transition, self._process_noise, noise, kalman.measured_rows(s)
            )
        if searching and memory.hypothesis_predictions is None:
            self._delay_search.predict(memory, self.problem.model_vector, s.sample_time)

    def _leg_jacobian(self, state: np.ndarray) -> np.ndarray:
        """``J = dL/dq`` (6x6) at the pose of ``state``."""
        legs = self._legs_one
        legs.inputs[0][:, 0] = state
        legs.inputs[1][:, 0] = self.problem.model_vector
        legs()
        return legs.outputs[1].copy()

    def prepare(self, state: object, pose_ref: object, rate_ref: object) -> None:
        """Solve the first step ahead, for the state and reference expected at the first step.

        A first step costs many ordinary ones: it starts cold and is iterated to convergence.
        This runs it now on ``state`` and the reference and keeps its forces and the memory it
        leaves; a first :meth:`step` given exactly these inputs (and no new settings or
        parameters in between) returns them at once. The reference given is kept: a first step
        given the same one is in a host that steps in Jacobi order (:meth:`reference_lead`),
        which is what that step assumes. In Gauss-Seidel order the first step's reference is
        the next sample's, so this also solves the first step for the reference a sample on
        (extrapolated with its rate); a first step with other inputs starts from the plan solved
        for its order and runs ``first_step_qps`` QPs. Call it before the first step, for example
        with the initial values when leaving initialization; once the controller has stepped it
        does nothing.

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
        reference = np.concatenate([np.ravel(pose_ref), np.ravel(rate_ref)]).astype(float)
        self._start_from(reference)
        try:
            result = self.step(state, pose_ref, rate_ref)
        finally:  # (the reference is kept even when it cannot be prepared for: it tells the step order)
            memory = self.memory
            self._start_from(reference)
        guesses = {1: (memory.plan, memory.states)}
        # Gauss-Seidel order's first reference is the next sample's: the one given, a sample on.
        ahead = np.concatenate([reference[:6] + self.settings.sample_time * reference[6:], reference[6:]])
        try:  # from the plan just solved: a nearby problem, fewer QPs than from cold
            self._step(state, ahead[:6], ahead[6:], warm=guesses[1])
            guesses[0] = (self.memory.plan, self.memory.states)
        except ParameterError:  # (a reference a sample on that is unreachable: no guess for that order)
            pass
        finally:
            self._start_from(reference)
        inputs = np.concatenate([np.ravel(state), reference])
        self._prepared = PreparedStep(inputs, memory, result, guesses)

    def _start_from(self, reference: np.ndarray) -> None:
        """A cold start that knows the reference set before the first step."""
        self.reset()
        self.memory.initial_reference = reference.copy()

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
        legs.inputs[1][:, 0] = self.problem.model_vector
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
        last sample (the acceleration), which it keeps. The preview starts :meth:`reference_lead`
        samples ahead; when that is not zero it is a cubic: the jerk (the acceleration's change)
        moves the acceleration, which belongs half a sample back, to now. Without a lead the
        quadratic tracks better (docs/design.md).
        """
        s, memory = self.settings, self.memory
        h = s.sample_time
        lead = self.reference_lead()
        pose, rate = reference[:6], reference[6:]
        acceleration, jerk = np.zeros(6), np.zeros(6)
        if memory.previous_rate_ref is not None:
            acceleration = (rate - memory.previous_rate_ref) / h
            if memory.previous_acceleration_ref is not None and lead:
                jerk = (acceleration - memory.previous_acceleration_ref) / h
            memory.previous_acceleration_ref = acceleration
        memory.previous_rate_ref = rate
        acceleration = acceleration + 0.5 * h * jerk
        ahead = s.sample_time * (np.arange(s.horizon) + lead)[:, None]
        return (
            pose + ahead * rate + ahead**2 / 2 * acceleration + ahead**3 / 6 * jerk,
            rate + ahead * acceleration + ahead**2 / 2 * jerk,
            acceleration + ahead * jerk,
        )

    def reference_lead(self) -> int:
        """Samples from the reference's instant to the first predicted node's, less one.

        The reference's lag plus the actuation delay, which is the reference's lag (Jacobi
        order delays both by a sample) as far as the loop delay allows; the rest of the loop
        delay is the measurement's (docs/design.md, "Loop delay").
        """
        memory = self.memory
        lag = max(int(memory.reference_lag), 0)
        return lag + min(lag, max(int(memory.loop_delay), 0))

    def _hold(self, pose_preview: np.ndarray, rate_preview: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Forces (N, 6) along the preview from the prediction model's inverse dynamics (``u_s``)."""
        hold_map = self._hold_map
        hold_map.inputs[0][:] = pose_preview.T
        hold_map.inputs[1][:] = rate_preview.T
        hold_map.inputs[2][:] = acceleration.T
        hold_map.inputs[3][:] = self.problem.model_vector[:, None]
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
        _, a, b = self.functions.stage(np.concatenate([pose, rate]), force, self.problem.model_vector, s.sample_time)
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
