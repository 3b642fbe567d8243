"""The real-time iteration's QP, solved in stages, each answer checked against the rows it left out.

A left-out row can only raise the optimal cost, so an answer that keeps every left-out bound
is the full QP's answer too (a kept soft bound has zero slack). The stages, cheapest first:

1. the minimiser without any bound: a Riccati recursion over the horizon (compiled,
   :mod:`lq_steps`), whose matrices can be prepared before the measurement; all a tracking
   step needs;
2. the states eliminated (condensing, numpy), then DAQP (a dual active-set solver for dense
   QPs, in CasADi) on the dense QP in the ``6 N`` forces with the hard bounds on ``u`` and
   ``du``;
3. the same with the soft bounds of eq. 16 (pose and leg stroke) and their slack as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import NmpcProblem
from stewart_fmu.control.shooting import ShootingIntervals


@dataclass(frozen=True)
class QpAnswer:
    """A solved step: the forces (6N, N) and the predicted states at nodes 1..N (N, 12), or why not."""

    forces: np.ndarray | None
    predicted: np.ndarray | None
    message: str = ""
    iterations: int = 1
    """How many QPs (SQP iterations) the step solved."""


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


def condense(
    a_all: np.ndarray, b_all: np.ndarray, plan: np.ndarray, states: np.ndarray, ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The states at nodes 1..N as ``X = free + G U`` in the stacked forces ``U`` (6N).

    From ``dx_{j+1} = A_j dx_j + B_j du_j + d_j``, ``dx_0 = 0``, with the defects ``d_j`` (the
    end states less the next linearisation points). Returns ``G`` (N, 12, 6N) and ``free`` (N, 12).
    """
    n = plan.shape[0]
    nu = 6 * n
    defects = ends - states[1:]
    sensitivity = np.zeros((n, 12, nu))
    offset = np.zeros((n, 12))
    previous_g, previous_c = np.zeros((12, nu)), np.zeros(12)
    for j in range(n):
        previous_g = a_all[j] @ previous_g
        previous_g[:, 6 * j : 6 * j + 6] += b_all[j]
        previous_c = a_all[j] @ previous_c + defects[j]
        sensitivity[j], offset[j] = previous_g, previous_c
    return sensitivity, states[1:] + offset - sensitivity @ plan.ravel()


class StagedQp:
    """The QP of one real-time iteration for one setting (rebuilt when the settings change).

    Parameters
    ----------
    functions : NmpcFunctions
        The Riccati recursion's stage functions.
    problem : NmpcProblem
        Weights, bounds, horizon and the model's parameters.

    """

    def __init__(self, functions: NmpcFunctions, problem: NmpcProblem) -> None:
        self.problem = problem
        s, cost = problem.settings, problem.cost
        n = s.horizon
        nu = 6 * n
        # The Riccati recursion for the unbounded minimiser: its matrices over stages 1..N-1
        # (prepared), over stage 0, then its vectors and the forward pass.
        self.lq_matrices = BufferedFunction(_lq_matrix_pass(functions, n - 1))
        self.lq_first = BufferedFunction(functions.lq_matrix)
        self.lq = BufferedFunction(_lq_solve(functions, n))
        cost.fill_riccati(self.lq_matrices, self.lq_first, self.lq)
        bound = np.full(nu, s.dF_max)
        self._change_bound = bound
        self._change_bound_first = bound.copy()
        self._change_bound_first[:6] = np.inf  # no previous force: the first change is free
        # Two QPs with the same objective: the tracking QP (forces, their bounds and the du rows)
        # and the full QP, which adds the soft bounds' 24 N rows and the slack. Solved first, the
        # small one is the answer whenever it keeps every soft bound.
        self.qp_tracking = _dense_qp("nmpc_qp_tracking", nu, nu)
        self.qp_tracking.input("a")[:] = cost.difference
        self.qp_tracking.input("lbx")[:, 0] = s.F_min
        self.qp_tracking.input("ubx")[:, 0] = s.F_max
        n_var, n_con = nu + 12, 30 * n
        self.qp = _dense_qp("nmpc_qp", n_var, n_con)
        # Fixed parts of the full QP: the du rows and the slack columns of the soft bounds.
        constraints = self.qp.input("a")
        constraints[:nu, :nu] = cost.difference
        slack_pose = np.tile(np.hstack([np.eye(6), np.zeros((6, 6))]), (n, 1))
        slack_legs = np.tile(np.hstack([np.zeros((6, 6)), np.eye(6)]), (n, 1))
        for block, slack in enumerate((slack_pose, -slack_pose, slack_legs, -slack_legs)):
            rows = slice(nu * (block + 1), nu * (block + 2))
            constraints[rows, nu:] = slack
        # ... the slack's weight T, and the bounds on the forces (hard) and the slack (s >= 0).
        self.qp.input("h")[nu:, nu:] = np.diag(cost.slack_weight)
        self.qp.input("lbx")[:, 0] = np.r_[np.full(nu, s.F_min), np.zeros(12)]
        self.qp.input("ubx")[:, 0] = np.r_[np.full(nu, s.F_max), np.full(12, np.inf)]

    def riccati_matrices(
        self, terminal: np.ndarray, a_rest: np.ndarray, b_rest: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Riccati equation over stages 1..N-1 with their models ``a_rest``, ``b_rest``: ``W``, ``K``, ``H_inv``."""
        matrices = self.lq_matrices
        value = matrices.input("W_after")
        value[:] = 0.0
        value[:12, :12] = terminal
        matrices.input("A")[:] = a_rest.transpose(1, 0, 2).reshape(12, -1)
        matrices.input("B")[:] = b_rest.transpose(1, 0, 2).reshape(12, -1)
        matrices()
        values, gains, inverses = matrices.outputs
        return values.copy(), gains.copy(), inverses.copy()

    def minimise_unbounded(
        self,
        memory: NmpcMemory,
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
        Riccati equation over stages 1..N-1 (:meth:`riccati_matrices`), solved here when
        None. Returns the forces (6N) and the predicted states at nodes 1..N (N, 12).
        """
        n = self.problem.settings.horizon
        terminal, previous = memory.terminal_weight, memory.previous_force
        values, gains, inverses = riccati or self.riccati_matrices(terminal, a_all[1:], b_all[1:])
        first = self.lq_first
        first.input("W")[:] = values[:, :18]
        first.input("A")[:] = a_all[0]
        first.input("B")[:] = b_all[0]
        first.input("s")[:, 0] = self.problem.cost.first_change_weight(previous)
        first()
        lq = self.lq
        linear, start, value_after, gain, inverse, a, b, c, pose_target, _, hold_in = lq.inputs[:11]
        linear[:12, 0] = -terminal @ target[-1]
        start[:12, 0] = x0
        start[12:, 0] = 0.0 if previous is None else previous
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

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """One iteration from the linearisation points of ``intervals`` (every end state known).

        ``target`` (N, 12) is the reference at nodes 1..N, its pose less the bias; ``hold``
        (N, 6) the forces ``u_s`` that hold it (N).
        """
        problem = self.problem
        s, params = problem.settings, problem.params
        n = s.horizon
        nu = 6 * n
        plan, states, x_next = intervals.plan, intervals.states, intervals.ends
        a_all, b_all = memory.model_a, memory.model_b
        previous, bias = memory.previous_force, memory.bias
        difference = problem.cost.difference
        change_offset = np.zeros(nu)
        if previous is None:  # no previous force to change from: the first change is free
            change_bound = self._change_bound_first
        else:
            change_bound = self._change_bound
            change_offset[:6] = previous
        # Soft output bounds (eq. 16) on the pose and the leg lengths at nodes 1..N.
        lengths, leg_jacobians = intervals.lengths, intervals.leg_jacobians

        def bounds_kept(forces: np.ndarray, pose: np.ndarray, hard: bool) -> bool:
            """Whether ``forces`` (6N) and the poses they give at nodes 1..N keep the bounds left out."""
            if hard and not (
                s.F_min <= forces.min()
                and forces.max() <= s.F_max
                and np.all(np.abs(difference @ forces - change_offset) <= change_bound)
            ):
                return False
            lengths_then = lengths + np.einsum("nij,nj->ni", leg_jacobians, pose - states[1:, :6])
            biased = pose + bias
            return bool(
                np.all(biased >= s.pose_lower)
                and np.all(biased <= s.pose_upper)
                and params.L_min <= lengths_then.min()
                and lengths_then.max() <= params.L_max
            )

        # While the platform tracks, no bound is active and the first stage is enough.
        affine = x_next - (a_all @ states[:-1, :, None] + b_all @ plan[:, :, None])[:, :, 0]
        unbounded, predicted = self.minimise_unbounded(
            memory, x0, a_all, b_all, affine, target, hold, intervals.riccati
        )
        if bounds_kept(unbounded, predicted[:, :6], hard=True):
            return QpAnswer(unbounded, predicted)

        sensitivity, free = condense(a_all, b_all, plan, states, x_next)
        hessian, gradient = problem.cost.condensed(sensitivity, free, target, hold, memory.terminal_weight, previous)

        tracking = self.qp_tracking
        tracking.input("h")[:] = hessian
        tracking.input("g")[:, 0] = gradient
        tracking.input("lba")[:, 0] = change_offset - change_bound
        tracking.input("uba")[:, 0] = change_offset + change_bound
        forces, _ = self.run_qp(tracking, nu)
        if forces is not None and bounds_kept(forces, free[:, :6] + sensitivity[:, :6, :] @ forces, hard=False):
            return QpAnswer(forces, free + sensitivity @ forces)

        forces, why = self._full_qp(intervals, sensitivity, free, hessian, gradient, bias, change_offset, change_bound)
        if forces is None:
            return QpAnswer(None, None, why)
        return QpAnswer(forces, free + sensitivity @ forces)

    def _full_qp(
        self,
        intervals: ShootingIntervals,
        sensitivity: np.ndarray,
        free: np.ndarray,
        hessian: np.ndarray,
        gradient: np.ndarray,
        bias: np.ndarray,
        change_offset: np.ndarray,
        change_bound: np.ndarray,
    ) -> tuple[np.ndarray | None, str]:
        """The QP with the soft bounds of eq. 16 (pose and leg stroke, linearised) and their slack."""
        s, params = self.problem.settings, self.problem.params
        n = s.horizon
        nu = 6 * n
        lengths, leg_jacobians, states = intervals.lengths, intervals.leg_jacobians, intervals.states
        g_all_pose = sensitivity[:, :6, :]
        g_legs = (leg_jacobians @ g_all_pose).reshape(-1, nu)
        legs_free = lengths + np.einsum("nij,nj->ni", leg_jacobians, free[:, :6] - states[1:, :6])
        pose_free = free[:, :6] + bias
        g_all_pose = g_all_pose.reshape(-1, nu)
        qp = self.qp
        constraints = qp.input("a")
        for block, rows in enumerate((g_all_pose, g_all_pose, g_legs, g_legs)):
            constraints[nu * (block + 1) : nu * (block + 2), :nu] = rows
        inf = np.full(6 * n, np.inf)
        pose_low = (s.pose_lower - pose_free).ravel()
        pose_high = (s.pose_upper - pose_free).ravel()
        legs_low = (params.L_min - legs_free).ravel()
        legs_high = (params.L_max - legs_free).ravel()
        lower = np.concatenate([change_offset - change_bound, pose_low, -inf, legs_low, -inf])
        upper = np.concatenate([change_offset + change_bound, inf, pose_high, inf, legs_high])

        qp.input("h")[:nu, :nu] = hessian  # the slack block and the variable bounds are fixed in __init__
        qp.input("g")[:nu, 0] = gradient
        qp.input("lba")[:, 0] = lower
        qp.input("uba")[:, 0] = upper
        return self.run_qp(qp, nu)

    def run_qp(self, qp: BufferedFunction, nu: int) -> tuple[np.ndarray | None, str]:
        """Solve a QP whose data is set: its forces (clipped to their bounds), or None and why not."""
        s = self.problem.settings
        try:
            qp()
        except RuntimeError as error:  # CasADi refuses an ill-posed QP (for example NaN data)
            return None, f"QP rejected: {str(error).splitlines()[-1]}"
        # The QP meets the bounds to its tolerance (1e-14 N); the applied forces meet them exactly.
        forces = np.clip(qp.output("x")[:nu, 0], s.F_min, s.F_max)
        stats = qp.stats()
        if not stats.get("success", False) or not np.all(np.isfinite(forces)):
            return None, f"QP failed ({stats.get('return_status', 'unknown')})"
        return forces, ""
