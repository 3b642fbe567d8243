"""Nonlinear model predictive control of the platform (the paper's eqs. 12-17, SPEC.md section 5).

One real-time iteration per sample (a Gauss-Newton SQP step, warm started from the shifted
previous plan):

1. every interval's end state is computed exactly (one RK4 step from the shifted plan); the
   transition matrices of the first interval (from the measurement) and of ``relinearise - 1``
   others in turn are computed afresh, the rest are reused from earlier samples (compiled C,
   :class:`NmpcFunctions`);
2. the QP, with the objective of eq. 15, the hard bounds on ``u`` and ``du`` and the soft
   bounds of eq. 16, is solved in stages: its minimiser without bounds (a Riccati recursion
   over the horizon, compiled: :mod:`lq_steps`) when that keeps every bound; else the states
   are eliminated (condensing, numpy), leaving a dense QP in the ``6 N`` forces and the
   slack ``s`` of the soft bounds, which DAQP (a dual active-set solver for dense QPs, in
   CasADi) solves with the hard bounds, else with all of them. Each stage's answer is the
   full QP's.

Objective (eq. 15), over nodes ``j = 1..N`` and intervals ``j = 0..N-1``::

    sum ||y_j - r_j||^2_Q + ||u_j - u_s,j||^2_R + ||du_j||^2_S + ||s||^2_T  (+ terminal cost)

with ``y_j = q_j + y_hat`` (the bias of eqs. 13-14: measured pose minus the pose that the
previous sample predicted for now), ``r_j`` the reference previewed from its value and rate
(and the rate's change since the last sample), ``u_s,j`` the prediction model's inverse
dynamics along the preview, and, because the open loop is unstable and the horizon short,
the cost of the last node replaced by ``||x_N - x_ref,N||^2_P`` with ``P`` from the discrete
Riccati equation of the model linearised at the reference.

Timing convention: the reference given to :meth:`Nmpc.step` is the target of the first
predicted node, one sample after the measured state (what a Gauss-Seidel master delivers when
the trajectory steps before the controller).

Phases: :meth:`Nmpc.step` is the feedback phase, from the measurement to the forces (the first
interval linearised from the measured state, ``u_s``, the Riccati equation's first stage and
the recursion's vectors, the bound checks). :meth:`Nmpc.prepare_next`, called once the forces
are out, is the preparation phase: the next step's work that needs no measurement (the shifted
plan, the other intervals' end states and sensitivities, the leg lengths at the predicted
nodes, the Riccati equation over the other stages). A step that finds it not done does it
first, with the same numbers.

First step: a cold step costs several ordinary ones (every interval linearised and the terminal
weight's Riccati equation solved). :meth:`Nmpc.prepare`, given the initial state and reference
before the first measurement is due (the NMPC FMU calls it when it leaves initialization mode),
does that work ahead, so that the first step is an ordinary feedback phase.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.riccati import solve_dare
from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import POSE_NAMES, RATE_NAMES, RATE_UNITS

STATUS_SOLVED = 0
STATUS_FALLBACK = 1
"""The QP failed: the shifted previous plan was applied."""

_REFERENCE_NAMES = tuple(f"{name}_ref" for name in (*POSE_NAMES, *RATE_NAMES))
MAX_REFERENCE_RATE = 10.0
"""Largest reference rate accepted (m/s, rad/s): far above any reachable motion of the platform."""
PREPARED_STATE_TOLERANCE = 1e-6
"""How far (m, rad, m/s, rad/s) the first measured state may lie from the prepared one for the
preparation to be used; beyond it the first step starts cold."""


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
        Why the QP failed (empty when solved).

    """

    force: np.ndarray
    status: int
    solve_time: float
    message: str = ""


@dataclass(frozen=True)
class _QpWeights:
    """The parts of the condensed QP that only the settings change (built once per setting)."""

    q: np.ndarray
    """Q at nodes 1..N-1, flattened (1/m^2, 1/rad^2)."""
    r: np.ndarray
    """R at every interval, flattened (1/N^2)."""
    fixed: np.ndarray
    """The Hessian's force terms: R + D^T S D (1/N^2)."""
    fixed_first: np.ndarray
    """The same without the weight on the first change (no previous force yet)."""
    change_bound: np.ndarray
    """Bound on every force change (N)."""
    change_bound_first: np.ndarray
    """The same with the first change unbounded."""

    @classmethod
    def of(cls, s: NmpcSettings, difference: np.ndarray) -> _QpWeights:
        n = s.horizon
        r = np.tile(s.R, n)
        s_weight = np.tile(s.S, n)
        first_free = s_weight.copy()
        first_free[:6] = 0.0
        bound = np.full(6 * n, s.dF_max)
        bound_first = bound.copy()
        bound_first[:6] = np.inf
        return cls(
            q=np.tile(s.Q, n - 1),
            r=r,
            fixed=np.diag(r) + difference.T @ (s_weight[:, None] * difference),
            fixed_first=np.diag(r) + difference.T @ (first_free[:, None] * difference),
            change_bound=bound,
            change_bound_first=bound_first,
        )


@dataclass
class ShootingIntervals:
    """One step's shooting intervals at their linearisation points (what the preparation makes).

    Their transition matrices are the controller's ``_model_a`` and ``_model_b``.
    """

    plan: np.ndarray
    """Forces (N, 6) to linearise at (N)."""
    states: np.ndarray
    """States (N + 1, 12) to linearise at; row 0 is the measured state once the step has it."""
    ends: np.ndarray
    """Each interval's end state (N, 12), the nonlinear RK4 step; row 0 once the step has it."""
    lengths: np.ndarray
    """Leg lengths (N, 6) at nodes 1..N (m)."""
    leg_jacobians: np.ndarray
    """Their Jacobians ``dL/dq`` (N, 6, 6)."""
    values: np.ndarray | None = None
    """The Riccati equation at nodes 1..N-1 (:func:`_lq_matrix_pass`): the value ``W`` (18 x 18 (N - 1)),"""
    gains: np.ndarray | None = None
    """... the gains ``K`` (6 x 18 (N - 1)) ..."""
    inverses: np.ndarray | None = None
    """... and ``H_inv`` (6 x 6 (N - 1)); None until prepared (and after new weights)."""

    @property
    def riccati(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(values, gains, inverses)``, or None when not prepared."""
        return None if self.values is None else (self.values, self.gains, self.inverses)


def _plain(array: np.ndarray | None) -> list | None:
    """An array as nested lists (a snapshot's plain data), None kept."""
    return None if array is None else array.tolist()


def _array(data: list | None) -> np.ndarray | None:
    """The array of :func:`_plain`'s lists, None kept."""
    return None if data is None else np.asarray(data, dtype=float)


def _reverse(matrix: ca.MX, width: int) -> ca.MX:
    """The blocks of ``width`` columns of ``matrix`` in reverse order."""
    return ca.horzcat(*reversed(ca.horzsplit(matrix, width)))


def _lq_matrix_pass(functions: NmpcFunctions, stages: int) -> ca.Function:
    """The Riccati equation backward over ``stages`` stages, as one function (see :mod:`lq_steps`).

    Inputs in stage order: the value ``W_after`` after the last stage; ``A``, ``B`` side by side;
    ``on``, ``q``, ``r`` and ``s`` per stage. Outputs in stage order: the value ``W`` at each
    stage's node (18 x 18 stages), the gains ``K`` (6 x 18 stages) and ``H_inv`` (6 x 6 stages).
    """
    names = ["W_after", "A", "B", "on", "q", "r", "s"]
    rows, widths = (12, 12, 1, 6, 6, 6), (12, 6, 1, 1, 1, 1)
    shapes = [(18, 18)] + [(r, w * stages) for r, w in zip(rows, widths, strict=True)]
    symbols = [ca.MX.sym(name, *shape) for name, shape in zip(names, shapes, strict=True)]
    value, *per_stage = symbols
    backward = functions.lq_matrix.mapaccum("nmpc_lq_matrix_pass", stages, 1)
    outputs = backward(value, *(_reverse(m, w) for m, w in zip(per_stage, widths, strict=True)))
    in_order = [_reverse(m, w) for m, w in zip(outputs, (18, 18, 6), strict=True)]
    return ca.Function("nmpc_lq_matrices", symbols, in_order, names, ["W", "K", "H_inv"])


def _lq_solve(functions: NmpcFunctions, n: int) -> ca.Function:
    """The Riccati recursion's vectors backward, then the forward pass, over ``n`` stages, as one function.

    Inputs in stage order: the terminal ``w``; the start ``z0 = [x0; u_prev]``; per stage the
    value ``W`` after it, its ``K`` and ``H_inv`` (:func:`_lq_matrix_pass`), ``A``, ``B``,
    ``c``, the pose target ``t``, ``on``, ``u_s``, ``q`` and ``r``, side by side. Outputs: the
    forces ``u`` (6 x n) and the predicted ``z`` at stages 1..n (18 x n).
    """
    names = ["w", "z0", "W", "K", "H_inv", "A", "B", "c", "t", "on", "u_s", "q", "r"]
    rows, widths = (18, 6, 6, 12, 12, 12, 6, 1, 6, 6, 6), (18, 18, 6, 12, 6, 1, 1, 1, 1, 1, 1)
    shapes = [(18, 1), (18, 1)] + [(r, w * n) for r, w in zip(rows, widths, strict=True)]
    symbols = [ca.MX.sym(name, *shape) for name, shape in zip(names, shapes, strict=True)]
    linear, start, *per_stage = symbols
    _, gains, _, a, b, c = per_stage[:6]
    vector = functions.lq_vector.mapaccum("nmpc_lq_vector_pass", n, 1)
    _, feedforward = vector(linear, *(_reverse(m, w) for m, w in zip(per_stage, widths, strict=True)))
    forward = functions.lq_forward.mapaccum("nmpc_lq_forward_pass", n, 1)
    states, forces = forward(start, gains, _reverse(feedforward, 1), a, b, c)
    return ca.Function("nmpc_lq_solve", symbols, [forces, states], names, ["u", "z"])


def _dense_qp(name: str, n_var: int, n_con: int) -> BufferedFunction:
    """DAQP for a dense QP with ``n_var`` variables and ``n_con`` general constraints, bound to numpy.

    Its own failures are reported by its stats (``error_on_fail`` off), not raised.
    """
    sparsity = {"h": ca.Sparsity.dense(n_var, n_var), "a": ca.Sparsity.dense(n_con, n_var)}
    return BufferedFunction(ca.conic(name, "daqp", sparsity, {"error_on_fail": False}), densify=False)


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

    """

    def __init__(
        self,
        settings: NmpcSettings | None = None,
        params: PlatformParameters | None = None,
        functions: NmpcFunctions | None = None,
    ) -> None:
        self.functions = functions or NmpcFunctions.build()
        self.params = params or PlatformParameters()
        self.p = self.params.to_vector()
        self.settings = settings or NmpcSettings()
        # The state that prepare() ran the first step from; None once a step has used (or dropped) it.
        self._prepared_for: np.ndarray | None = None
        self._build()
        self.reset()

    # -- configuration -----------------------------------------------------------------
    def set_parameters(self, params: PlatformParameters) -> None:
        """Change the prediction model's parameters (takes effect at the next step)."""
        self.params = params
        self.p = params.to_vector()
        self._terminal_weight = None
        self._forget_models()

    def set_settings(self, settings: NmpcSettings) -> None:
        """Change weights, bounds or horizon (a new horizon restarts from a cold plan).

        A new sample time relinearises every interval at the next step.
        """
        horizon_changed = settings.horizon != self.settings.horizon
        sample_time_changed = settings.sample_time != self.settings.sample_time
        self.settings = settings
        self._build()
        if horizon_changed:
            self.reset()
        elif sample_time_changed:
            self._forget_models()
        elif self._next is not None:  # the prepared Riccati matrices used the old weights
            self._next.values = self._next.gains = self._next.inverses = None

    def _build(self) -> None:
        s = self.settings
        n = s.horizon
        nu = 6 * n
        self._fresh = min(s.relinearise, n)
        # Linearised intervals: all of them (cold), the first (feedback), the others in turn (preparation).
        self._stage_all = BufferedFunction(self.functions.stage.map(n))
        self._stage_first = BufferedFunction(self.functions.stage)
        self._stage_others = BufferedFunction(self.functions.stage.map(self._fresh - 1))
        self._interval_map = BufferedFunction(self.functions.interval.map(n - self._fresh)) if self._fresh < n else None
        self._legs_map = BufferedFunction(self.functions.legs.map(n))
        self._legs_one = BufferedFunction(self.functions.legs)
        self._hold_map = BufferedFunction(self.functions.hold.map(n))
        # The Riccati recursion for the unbounded minimiser: its matrices over stages 1..N-1
        # (prepared), over stage 0, then its vectors and the forward pass. Weights fixed per setting.
        self._lq_matrices = BufferedFunction(_lq_matrix_pass(self.functions, n - 1))
        self._lq_first = BufferedFunction(self.functions.lq_matrix)
        self._lq = BufferedFunction(_lq_solve(self.functions, n))
        self._lq_matrices.input("on")[:] = 1.0
        self._lq_first.input("on")[:] = 0.0  # node 0 is measured: no pose cost
        self._lq.input("on")[:] = np.r_[0.0, np.ones(n - 1)]
        self._lq_matrices.input("s")[:] = s.S[:, None]  # stage 0's depends on the previous force
        for function in (self._lq_matrices, self._lq_first, self._lq):
            function.input("q")[:] = s.Q[:, None]
            function.input("r")[:] = s.R[:, None]
        # du_j = u_j - u_{j-1}: D U - e, with e = [u_prev, 0, ...]
        self._difference = np.eye(nu) - np.eye(nu, k=-6)
        self._weights = _QpWeights.of(s, self._difference)
        # Two QPs with the same objective: the tracking QP (forces, their bounds and the du rows)
        # and the full QP, which adds the soft bounds' 24 N rows and the slack. Solved first, the
        # small one is the answer whenever it keeps every soft bound (see _solve).
        self._qp_tracking = _dense_qp("nmpc_qp_tracking", nu, nu)
        self._qp_tracking.input("a")[:] = self._difference
        self._qp_tracking.input("lbx")[:, 0] = s.F_min
        self._qp_tracking.input("ubx")[:, 0] = s.F_max
        n_var, n_con = nu + 12, 30 * n
        self._qp = _dense_qp("nmpc_qp", n_var, n_con)
        # Fixed parts of the full QP: the du rows and the slack columns of the soft bounds.
        constraints = self._qp.input("a")
        constraints[:nu, :nu] = self._difference
        slack_pose = np.tile(np.hstack([np.eye(6), np.zeros((6, 6))]), (n, 1))
        slack_legs = np.tile(np.hstack([np.zeros((6, 6)), np.eye(6)]), (n, 1))
        for block, slack in enumerate((slack_pose, -slack_pose, slack_legs, -slack_legs)):
            rows = slice(nu * (block + 1), nu * (block + 2))
            constraints[rows, nu:] = slack
        # ... the slack's weight T, and the bounds on the forces (hard) and the slack (s >= 0).
        self._qp.input("h")[nu:, nu:] = np.diag(np.r_[np.full(6, s.T_pose), np.full(6, s.T_leg)])
        self._qp.input("lbx")[:, 0] = np.r_[np.full(nu, s.F_min), np.zeros(12)]
        self._qp.input("ubx")[:, 0] = np.r_[np.full(nu, s.F_max), np.full(12, np.inf)]
        self._rollout = BufferedFunction(self.functions.interval.mapaccum(n))
        self._terminal_weight: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the plan, the bias, the previous sample and the terminal weight (a cold start next)."""
        self._terminal_weight: np.ndarray | None = None
        self._plan: np.ndarray | None = None  # (N, 6) forces
        self._states: np.ndarray | None = None  # (N + 1, 12) predicted states
        self._previous_force: np.ndarray | None = None
        self._previous_rate_ref: np.ndarray | None = None
        self._predicted_pose: np.ndarray | None = None
        self.bias = np.zeros(6)
        self._forget_models()

    def _forget_models(self) -> None:
        """Drop the intervals' transition matrices and the preparation (all are linearised at the next step)."""
        if self._prepared_for is not None:  # a prepared plan goes with its models
            self._plan = self._states = None
        self._model_a: np.ndarray | None = None  # (N, 12, 12)
        self._model_b: np.ndarray | None = None  # (N, 12, 6)
        self._cursor = np.array(0)  # the next interval to relinearise in turn (1 .. N-1)
        self._prepared_for = None
        # The next step's intervals, prepared (prepare_next); they go with the models, which the
        # preparation has already shifted, and are dropped only together with them.
        self._next: ShootingIntervals | None = None

    # -- state -----------------------------------------------------------------------------
    _SNAPSHOT = (
        "_plan",
        "_states",
        "_previous_force",
        "_previous_rate_ref",
        "_predicted_pose",
        "bias",
        "_terminal_weight",
        "_model_a",
        "_model_b",
        "_cursor",
        "_prepared_for",
    )

    def snapshot(self) -> dict:
        """The whole internal state as plain data: plan, predicted states, bias, warm start, preparation."""
        state = {name: _plain(getattr(self, name)) for name in self._SNAPSHOT}
        prepared = self._next
        state["_next"] = None if prepared is None else {k: _plain(v) for k, v in vars(prepared).items()}
        return state

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot` (taken with the same horizon)."""
        plan = snapshot["_plan"]
        if plan is not None and len(plan) != self.settings.horizon:
            raise ParameterError(
                f"the saved NMPC state has horizon {len(plan)}, the controller {self.settings.horizon}"
            )
        for name in self._SNAPSHOT:
            setattr(self, name, _array(snapshot[name]))
        prepared = snapshot["_next"]
        self._next = None if prepared is None else ShootingIntervals(**{k: _array(v) for k, v in prepared.items()})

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
        x0 = check_finite((*POSE_NAMES, *RATE_NAMES), state)
        reference = check_finite(_REFERENCE_NAMES, np.concatenate([np.ravel(pose_ref), np.ravel(rate_ref)]))
        s = self.settings
        h = s.sample_time
        if step_size is not None and abs(check_step_size(step_size) - h) > 1e-9 * h:
            raise ParameterError(
                f"step size = {step_size:g} s differs from the NMPC's sample_time = {h:g} s; "
                "step it at its sample time (or set sample_time)"
            )
        self._check_reference(reference)
        if self._prepared_for is not None and np.max(np.abs(x0 - self._prepared_for)) > PREPARED_STATE_TOLERANCE:
            self.reset()  # prepared for another state: start cold
        self._prepare_next()  # when the caller did not

        rate = reference[6:]
        acceleration = np.zeros(6) if self._previous_rate_ref is None else (rate - self._previous_rate_ref) / h
        self._previous_rate_ref = rate
        pose_preview, rate_preview = self._preview(reference[:6], rate, acceleration)
        if s.bias_correction and self._predicted_pose is not None:
            self.bias = x0[:6] - self._predicted_pose
        else:
            self.bias = np.zeros(6)
        hold = self._hold(pose_preview, rate_preview, acceleration)
        intervals = self._linearised(x0, hold)
        if self._terminal_weight is None:  # 2 ms, once per run (the linearisation at rest tracks worse)
            self._terminal_weight = self._riccati(pose_preview[-1], rate_preview[-1], hold[-1])
        target = np.hstack([pose_preview - self.bias, rate_preview])  # the pose less the bias

        # Non-finite intermediate numbers (a diverging prediction) fail the bound checks and then
        # the QP, which reports them; numpy's warnings would only repeat that on the host's stderr.
        with np.errstate(invalid="ignore", over="ignore"):
            force, status, message = self._solve(x0, intervals, target, hold)
        self._prepared_for = None
        self._previous_force = force
        return NmpcStep(force=force, status=status, solve_time=time.perf_counter() - start, message=message)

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
        self._prepare_next()
        return time.perf_counter() - start

    def _prepare_next(self, shift: bool = True) -> None:
        """Prepare the intervals of the next sample (``shift``) or of the same one again."""
        if self._next is not None or self._plan is None or self._model_a is None:
            return  # prepared already, or nothing to start from (the next step linearises every interval)
        if shift:
            for model in (self._model_a, self._model_b):
                model[:-1] = model[1:]  # interval j + 1 of this step is interval j of the next
            plan = np.vstack([self._plan[1:], self._plan[-1:]])  # the new last interval: a copy of the old
            states = np.vstack([self._states[1:], self._states[-1:]])  # row 0: replaced by the measurement
        else:
            plan, states = self._plan, self._states.copy()
        self._next = intervals = self._linearise_others(plan, states)
        if self._terminal_weight is not None:
            intervals.values, intervals.gains, intervals.inverses = self._riccati_matrices(
                self._model_a[1:], self._model_b[1:]
            )

    def prepare(self, state: object, pose_ref: object, rate_ref: object) -> None:
        """Do a cold first step ahead, from the state and reference expected at the first step.

        A cold step costs several ordinary ones: every interval is linearised, the Riccati
        equation solved, and code and memory touched for the first time. This one runs it on
        ``state`` and the reference and keeps what it made (sensitivities, terminal weight, the
        solved plan as the first step's starting guess, prepared as by :meth:`prepare_next`
        but not shifted) and none of its history (previous force, reference rate, predicted
        pose). Call it before the first :meth:`step`, for example with the initial values when
        leaving initialization; once the controller has stepped it does nothing. The first
        step uses the preparation when its measured state is within
        :data:`PREPARED_STATE_TOLERANCE` of ``state``, as an ordinary real-time iteration;
        otherwise it starts cold.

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
        if self._plan is not None and self._prepared_for is None:
            return
        self.reset()
        self.step(state, pose_ref, rate_ref)
        self._previous_force = self._previous_rate_ref = self._predicted_pose = None
        self.bias = np.zeros(6)
        self._prepared_for = self._states[0].copy()
        self._prepare_next(shift=False)  # the first step is for the same sample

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

    def _preview(self, pose: np.ndarray, rate: np.ndarray, acceleration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference pose and rate (N, 6) at nodes 1..N, from its value, rate and acceleration."""
        s = self.settings
        ahead = s.sample_time * np.arange(s.horizon)[:, None]
        return pose + ahead * rate + 0.5 * ahead**2 * acceleration, rate + ahead * acceleration

    def _hold(self, pose_preview: np.ndarray, rate_preview: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Forces (N, 6) along the preview from the prediction model's inverse dynamics (``u_s``)."""
        hold_map = self._hold_map
        hold_map.inputs[0][:] = pose_preview.T
        hold_map.inputs[1][:] = rate_preview.T
        hold_map.inputs[2][:] = acceleration[:, None]
        hold_map.inputs[3][:] = self.p[:, None]
        hold_map()
        return hold_map.outputs[0].T.copy()

    def _riccati(self, pose: np.ndarray, rate: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Terminal weight ``P`` from the discrete Riccati equation at the reference.

        Falls back to the stage weight on the pose where the equation has no stabilising
        solution (for example a prediction model that no force can control).
        """
        s = self.settings
        state_weight = np.diag(np.concatenate([s.Q, np.zeros(6)]))
        if not s.terminal_cost:
            return state_weight
        _, a, b = self.functions.stage(np.concatenate([pose, rate]), force, self.p, s.sample_time)
        try:
            return solve_dare(np.asarray(a), np.asarray(b), state_weight, np.diag(s.R))
        except np.linalg.LinAlgError:
            return state_weight

    def _run_interval(self, function: BufferedFunction, states: np.ndarray, forces: np.ndarray) -> list[np.ndarray]:
        """Call an interval-shaped function ``(x, u, p, h)`` (a map, or the rollout's mapaccum).

        ``states`` (k, 12) and ``forces`` (k, 6) are one row per interval (the rollout takes
        one start state); the outputs are the function's arrays, one column per interval.
        """
        function.inputs[0][:] = states.T
        function.inputs[1][:] = forces.T
        function.inputs[2][:] = self.p[:, None]
        function.inputs[3][:] = self.settings.sample_time
        function()
        return function.outputs

    def _linearised(self, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """The step's intervals: as prepared, with the first linearised now from ``x0``, else all now."""
        intervals, self._next = self._next, None
        if intervals is not None:
            intervals.states[0] = x0
            self._linearise(intervals, np.array([0]), self._stage_first)
            return intervals
        # No models to start from: every interval (copying the first's sensitivities to the rest
        # instead drove a leg out of its stroke with a 1 N per step force-change bound).
        n = self.settings.horizon
        self._model_a, self._model_b = np.empty((n, 12, 12)), np.empty((n, 12, 6))
        intervals = self._at_points(*self._points(x0, hold))
        self._linearise(intervals, np.arange(n), self._stage_all)
        return intervals

    def _points(self, x0: np.ndarray, hold: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forces (N, 6) and states (N + 1, 12) to linearise at, from ``x0``, when none were prepared.

        The plan as :meth:`prepare` left it, the shifted plan, or without a plan a rollout of
        ``hold`` (clipped to the bounds).
        """
        if self._plan is None:
            plan = np.clip(hold, self.settings.F_min, self.settings.F_max)
            rolled = self._run_interval(self._rollout, x0[None, :], plan)[0]
            return plan, np.vstack([x0[None, :], rolled.T])
        if self._prepared_for is not None:
            return self._plan, np.vstack([x0[None, :], self._states[1:]])
        plan = np.vstack([self._plan[1:], self._plan[-1:]])
        return plan, np.vstack([x0[None, :], self._states[2:], self._states[-1:]])

    def _linearise_others(self, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """Intervals 1..N-1 at ``plan`` and ``states``: exact end states, ``relinearise - 1`` linearised.

        The end states are always exact (the nonlinear RK4 step from each linearisation
        point). The transition matrices of ``relinearise - 1`` intervals in turn are computed
        afresh (and the first interval's by the step, from the measured state); the rest keep
        the ones they got at an earlier step, shifted along with the plan (interval ``j + 1``
        of the last step covers the time of interval ``j`` of this one). Like the frozen
        Jacobian within an interval, that changes the Gauss-Newton step, not the point it
        converges to, and costs a fraction of linearising every interval.
        """
        n = self.settings.horizon
        intervals = self._at_points(plan, states)
        others = (int(self._cursor) + np.arange(self._fresh - 1)) % (n - 1) + 1
        self._cursor = np.array(int(others[-1]))
        self._linearise(intervals, others, self._stage_others)
        kept_mask = np.ones(n, dtype=bool)
        kept_mask[0] = False
        kept_mask[others] = False
        if kept_mask.any():  # the other intervals' end states, without their sensitivities
            kept = np.flatnonzero(kept_mask)
            intervals.ends[kept] = self._run_interval(self._interval_map, states[kept], plan[kept])[0].T
        return intervals

    def _at_points(self, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """The intervals at ``plan`` and ``states`` with the leg lengths at nodes 1..N; no end state yet."""
        n = self.settings.horizon
        legs = self._legs_map
        legs.inputs[0][:] = states[1:].T
        legs.inputs[1][:] = self.p[:, None]
        legs()
        return ShootingIntervals(
            plan=plan,
            states=states,
            ends=np.full((n, 12), np.nan),
            lengths=legs.outputs[0].T.copy(),
            leg_jacobians=legs.outputs[1].reshape(6, n, 6).transpose(1, 0, 2).copy(),
        )

    def _linearise(self, intervals: ShootingIntervals, which: np.ndarray, stage: BufferedFunction) -> None:
        """End states and fresh transition matrices of the intervals ``which`` (``stage`` maps that many)."""
        count = which.size
        x_next, a, b = self._run_interval(stage, intervals.states[which], intervals.plan[which])
        self._model_a[which] = a.reshape(12, count, 12).transpose(1, 0, 2)
        self._model_b[which] = b.reshape(12, count, 6).transpose(1, 0, 2)
        intervals.ends[which] = x_next.T

    def _solve(
        self, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> tuple[np.ndarray, int, str]:
        """One iteration from the linearisation points of ``intervals`` (every end state known).

        ``target`` (N, 12) is the reference at nodes 1..N, its pose less the bias; ``hold``
        (N, 6) the forces ``u_s`` that hold it (N). Returns the force, the status and why.
        """
        s = self.settings
        n = s.horizon
        nu = 6 * n
        plan, states, x_next = intervals.plan, intervals.states, intervals.ends
        a_all, b_all = self._model_a, self._model_b
        change_offset = np.zeros(nu)
        if self._previous_force is None:  # no previous force to change from: the first change is free
            change_bound = self._weights.change_bound_first
        else:
            change_bound = self._weights.change_bound
            change_offset[:6] = self._previous_force
        # Soft output bounds (eq. 16) on the pose and the leg lengths at nodes 1..N.
        lengths, leg_jacobians = intervals.lengths, intervals.leg_jacobians

        def bounds_kept(forces: np.ndarray, pose: np.ndarray, hard: bool) -> bool:
            """Whether ``forces`` (6N) and the poses they give at nodes 1..N keep the bounds left out."""
            if hard and not (
                s.F_min <= forces.min()
                and forces.max() <= s.F_max
                and np.all(np.abs(self._difference @ forces - change_offset) <= change_bound)
            ):
                return False
            lengths_then = lengths + np.einsum("nij,nj->ni", leg_jacobians, pose - states[1:, :6])
            biased = pose + self.bias
            return bool(
                np.all(biased >= s.pose_lower)
                and np.all(biased <= s.pose_upper)
                and self.params.L_min <= lengths_then.min()
                and lengths_then.max() <= self.params.L_max
            )

        # The cheapest problem first, each answer checked against the rows it left out: the
        # minimiser without any bound (a Riccati recursion, compiled), the tracking QP (hard
        # bounds on u and du), the full QP (the soft bounds and their slack as well). An answer
        # that keeps every left-out bound is the full QP's answer too (a left-out row can only
        # raise the optimal cost, and a kept soft bound has zero slack). While the platform
        # tracks, no bound is active and the first is enough.
        affine = x_next - (a_all @ states[:-1, :, None] + b_all @ plan[:, :, None])[:, :, 0]
        unbounded, predicted = self._minimise_unbounded(x0, a_all, b_all, affine, target, hold, intervals.riccati)
        if bounds_kept(unbounded, predicted[:, :6], hard=True):
            return self._accept(x0, unbounded, predicted)

        # Condensing: X_{j+1} = X0_j + G_j U, from dx_{j+1} = A_j dx_j + B_j du_j + d_j, dx_0 = 0.
        defects = x_next - states[1:]
        sensitivity = np.zeros((n, 12, nu))
        offset = np.zeros((n, 12))
        previous_g, previous_c = np.zeros((12, nu)), np.zeros(12)
        for j in range(n):
            previous_g = a_all[j] @ previous_g
            previous_g[:, 6 * j : 6 * j + 6] += b_all[j]
            previous_c = a_all[j] @ previous_c + defects[j]
            sensitivity[j], offset[j] = previous_g, previous_c
        free = states[1:] + offset - sensitivity @ plan.ravel()  # (n, 12): X = free + G U

        # Nodes 1..N-1 carry the stage cost, node N the terminal weight (the stage weight when off).
        terminal = self._terminal_weight
        tracked = n - 1
        g_pose = sensitivity[:tracked, :6, :].reshape(-1, nu)
        q_weight = self._weights.q
        residual = (target[:tracked, :6] - free[:tracked, :6]).ravel()
        hessian = g_pose.T @ (q_weight[:, None] * g_pose)
        gradient = -g_pose.T @ (q_weight * residual)
        g_last = sensitivity[-1]
        hessian += g_last.T @ terminal @ g_last
        gradient -= g_last.T @ terminal @ (target[-1] - free[-1])
        gradient -= self._weights.r * hold.ravel()
        if self._previous_force is None:
            hessian += self._weights.fixed_first
        else:
            hessian += self._weights.fixed
            gradient[:6] -= s.S * self._previous_force  # D^T S (e = [u_prev, 0, ...]) = [S u_prev, 0, ...]

        tracking = self._qp_tracking
        tracking.input("h")[:] = hessian
        tracking.input("g")[:, 0] = gradient
        tracking.input("lba")[:, 0] = change_offset - change_bound
        tracking.input("uba")[:, 0] = change_offset + change_bound
        forces, _ = self._run_qp(tracking, nu)
        if forces is not None and bounds_kept(forces, free[:, :6] + sensitivity[:, :6, :] @ forces, hard=False):
            return self._accept(x0, forces, free + sensitivity @ forces)

        g_all_pose = sensitivity[:, :6, :]
        g_legs = (leg_jacobians @ g_all_pose).reshape(-1, nu)
        legs_free = lengths + np.einsum("nij,nj->ni", leg_jacobians, free[:, :6] - states[1:, :6])
        pose_free = free[:, :6] + self.bias
        g_all_pose = g_all_pose.reshape(-1, nu)
        qp = self._qp
        constraints = qp.input("a")
        for block, rows in enumerate((g_all_pose, g_all_pose, g_legs, g_legs)):
            constraints[nu * (block + 1) : nu * (block + 2), :nu] = rows
        inf = np.full(6 * n, np.inf)
        pose_low = (s.pose_lower - pose_free).ravel()
        pose_high = (s.pose_upper - pose_free).ravel()
        legs_low = (self.params.L_min - legs_free).ravel()
        legs_high = (self.params.L_max - legs_free).ravel()
        lower = np.concatenate([change_offset - change_bound, pose_low, -inf, legs_low, -inf])
        upper = np.concatenate([change_offset + change_bound, inf, pose_high, inf, legs_high])

        qp.input("h")[:nu, :nu] = hessian  # the slack block and the variable bounds are fixed in _build
        qp.input("g")[:nu, 0] = gradient
        qp.input("lba")[:, 0] = lower
        qp.input("uba")[:, 0] = upper
        forces, why = self._run_qp(qp, nu)
        if forces is None:
            return self._fallback(plan, states, why)
        return self._accept(x0, forces, free + sensitivity @ forces)

    def _riccati_matrices(self, a_rest: np.ndarray, b_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Riccati equation over stages 1..N-1 with their models ``a_rest``, ``b_rest``: ``W``, ``K``, ``H_inv``."""
        matrices = self._lq_matrices
        value = matrices.input("W_after")
        value[:] = 0.0
        value[:12, :12] = self._terminal_weight
        matrices.input("A")[:] = a_rest.transpose(1, 0, 2).reshape(12, -1)
        matrices.input("B")[:] = b_rest.transpose(1, 0, 2).reshape(12, -1)
        matrices()
        values, gains, inverses = matrices.outputs
        return values.copy(), gains.copy(), inverses.copy()

    def _minimise_unbounded(
        self,
        x0: np.ndarray,
        a_all: np.ndarray,
        b_all: np.ndarray,
        affine: np.ndarray,
        target: np.ndarray,
        hold: np.ndarray,
        riccati: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The QP's minimiser without bounds, by the Riccati recursion (:mod:`lq_steps`).

        The dynamics are ``x_{j+1} = A_j x_j + B_j u_j + affine_j``; ``target`` (N, 12) is the
        reference at nodes 1..N (pose with the bias taken off); ``riccati`` the prepared
        Riccati equation over stages 1..N-1 (:meth:`_riccati_matrices`), solved here when
        None. Returns the forces (6N) and the predicted states at nodes 1..N (N, 12).
        """
        n = self.settings.horizon
        terminal = self._terminal_weight
        values, gains, inverses = riccati or self._riccati_matrices(a_all[1:], b_all[1:])
        first = self._lq_first
        first.input("W")[:] = values[:, :18]
        first.input("A")[:] = a_all[0]
        first.input("B")[:] = b_all[0]
        first.input("s")[:, 0] = 0.0 if self._previous_force is None else self.settings.S
        first()
        lq = self._lq
        linear, start, value_after, gain, inverse, a, b, c, pose_target, _, hold_in = lq.inputs[:11]
        linear[:12, 0] = -terminal @ target[-1]
        start[:12, 0] = x0
        start[12:, 0] = 0.0 if self._previous_force is None else self._previous_force
        value_after[:, : 18 * (n - 1)] = values  # stage j's value after it is node j + 1's
        value_after[:, 18 * (n - 1) :] = 0.0
        value_after[:12, 18 * (n - 1) : 18 * (n - 1) + 12] = terminal
        gain[:, :18], gain[:, 18:] = first.output("K"), gains
        inverse[:, :6], inverse[:, 6:] = first.output("H_inv"), inverses
        a[:] = a_all.transpose(1, 0, 2).reshape(12, 12 * n)
        b[:] = b_all.transpose(1, 0, 2).reshape(12, 6 * n)
        c[:] = affine.T
        pose_target[:, 1:] = target[:-1, :6].T  # stage j carries node j's pose cost (none at node 0)
        hold_in[:] = hold.T
        lq()
        forces, states = lq.outputs
        return forces.T.flatten(), states[:12].T.copy()  # copies: the buffers are overwritten by the next call

    def _run_qp(self, qp: BufferedFunction, nu: int) -> tuple[np.ndarray | None, str]:
        """Solve a QP whose data is set: its forces (clipped to their bounds), or None and why not."""
        try:
            qp()
        except RuntimeError as error:  # CasADi refuses an ill-posed QP (for example NaN data)
            return None, f"QP rejected: {str(error).splitlines()[-1]}"
        # The QP meets the bounds to its tolerance (1e-14 N); the applied forces meet them exactly.
        forces = np.clip(qp.output("x")[:nu, 0], self.settings.F_min, self.settings.F_max)
        stats = qp.stats()
        if not stats.get("success", False) or not np.all(np.isfinite(forces)):
            return None, f"QP failed ({stats.get('return_status', 'unknown')})"
        return forces, ""

    def _accept(self, x0: np.ndarray, forces: np.ndarray, predicted: np.ndarray) -> tuple[np.ndarray, int, str]:
        """Keep the solved plan and its predicted states; the first force is the output."""
        self._plan = forces.reshape(self.settings.horizon, 6)
        self._states = np.vstack([x0[None, :], predicted])
        self._predicted_pose = predicted[0, :6]
        return self._plan[0].copy(), STATUS_SOLVED, ""

    def _fallback(self, plan: np.ndarray, states: np.ndarray, why: str) -> tuple[np.ndarray, int, str]:
        """Apply the shifted previous plan (clipped to the bounds) and keep it as the plan.

        Where that plan is not finite (no plan yet and unusable data), hold the previous force
        (zero before the first one): the output is always a finite force within the bounds.
        """
        s = self.settings
        previous = self._previous_force if self._previous_force is not None else np.zeros(6)
        force = plan[0] if np.all(np.isfinite(plan[0])) else previous
        force = np.clip(force, s.F_min, s.F_max)
        if self._previous_force is not None:
            force = np.clip(force, self._previous_force - s.dF_max, self._previous_force + s.dF_max)
        self._plan, self._states = plan, states
        self._predicted_pose = None
        return force, STATUS_FALLBACK, f"{why}: applied the shifted previous plan"
