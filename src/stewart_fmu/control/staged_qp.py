"""The real-time iteration's QP, solved in stages, each answer checked against the rows it left out.

A left-out row can only raise the optimal cost, so an answer that keeps every left-out bound
is the full QP's answer too (a kept soft bound has zero slack). The stages, cheapest first:

1. the minimiser without any bound: a Riccati recursion over the horizon (compiled,
   :mod:`lq_steps`), whose matrices can be prepared before the measurement; all a tracking
   step needs;
2. the states eliminated (condensing, :mod:`condensing`), then DAQP (a dual active-set solver
   for dense QPs, in CasADi) on the dense QP in the ``6 N`` forces with the hard bounds (the
   forces' range as variable bounds, the others as rows), first with the range alone;
3. the same with the soft bounds (eq. 16: pose and leg stroke) and their slacks as well.

Costs and bounds are the problem's declaration (:mod:`nmpc_problem`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control import lq_steps
from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.condensing import BoundRows, CondensedQp, NodePoints, condense
from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import COST_TERMS, FORCES, NmpcProblem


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


def _per_stage_layout(function: ca.Function, first: int) -> tuple[list[str], list[tuple[int, int]]]:
    """The names and shapes (rows, columns) of ``function``'s inputs from ``first`` on: one stage's."""
    names = function.name_in()[first:]
    return names, [(function.size1_in(i), function.size2_in(i)) for i in range(first, function.n_in())]


def _lq_matrix_pass(matrix: ca.Function, stages: int) -> ca.Function:
    """The Riccati equation backward over ``stages`` stages, as one function (see :mod:`lq_steps`).

    Inputs in stage order: the value ``W_after`` after the last stage; ``A``, ``B`` and the
    terms' weights ``w`` per stage, side by side. Outputs in stage order: the value ``W`` at
    each stage's node (18 x 18 stages), the gains ``K`` (6 x 18 stages) and ``H_inv`` (6 x 6
    stages).
    """
    names, shapes = _per_stage_layout(matrix, 1)
    widths = [w for _, w in shapes]
    symbols = [ca.MX.sym("W_after", 18, 18)]
    symbols += [ca.MX.sym(name, r, w * stages) for name, (r, w) in zip(names, shapes, strict=True)]
    value, *per_stage = symbols
    backward = matrix.mapaccum("nmpc_lq_matrix_pass", stages, 1)
    outputs = backward(value, *(_reverse(m, w) for m, w in zip(per_stage, widths, strict=True)))
    in_order = [_reverse(m, w) for m, w in zip(outputs, (18, 18, 6), strict=True)]
    return ca.Function("nmpc_lq_matrices", symbols, in_order, ["W_after", *names], ["W", "K", "H_inv"])


def _lq_solve(vector: ca.Function, forward_stage: ca.Function, n: int) -> ca.Function:
    """The Riccati recursion's vectors backward, then the forward pass, over ``n`` stages, as one function.

    Inputs in stage order: the terminal ``w_after``; the start ``z0 = [x0; u_prev]``; per stage
    the value ``W`` after it, its ``K`` and ``H_inv`` (:func:`_lq_matrix_pass`), ``A``, ``B``,
    ``c``, the reference state ``x_ref``, ``u_s`` and the terms' weights ``w``, side by side.
    Outputs: the forces ``u`` (6 x n) and the predicted ``z`` at stages 1..n (18 x n).
    """
    names, shapes = _per_stage_layout(vector, 1)
    widths = [w for _, w in shapes]
    symbols = [ca.MX.sym("w_after", 18, 1), ca.MX.sym("z0", 18, 1)]
    symbols += [ca.MX.sym(name, r, w * n) for name, (r, w) in zip(names, shapes, strict=True)]
    linear, start, *per_stage = symbols
    _, gains, _, a, b, c = per_stage[:6]
    backward = vector.mapaccum("nmpc_lq_vector_pass", n, 1)
    _, feedforward = backward(linear, *(_reverse(m, w) for m, w in zip(per_stage, widths, strict=True)))
    forward = forward_stage.mapaccum("nmpc_lq_forward_pass", n, 1)
    states, forces = forward(start, gains, _reverse(feedforward, 1), a, b, c)
    return ca.Function("nmpc_lq_solve", symbols, [forces, states], ["w_after", "z0", *names], ["u", "z"])


def _dense_qp(name: str, n_var: int, n_con: int) -> BufferedFunction:
    """DAQP for a dense QP with ``n_var`` variables and ``n_con`` general constraints, bound to numpy.

    Its own failures are reported by its stats (``error_on_fail`` off), not raised.
    """
    sparsity = {"h": ca.Sparsity.dense(n_var, n_var), "a": ca.Sparsity.dense(n_con, n_var)}
    return BufferedFunction(ca.conic(name, "daqp", sparsity, {"error_on_fail": False}), densify=False)


class StagedQp:
    """The QP of one real-time iteration for one setting (rebuilt when the settings change).

    Parameters
    ----------
    functions : NmpcFunctions
        The Riccati recursion's stage functions (built for :data:`COST_TERMS`; a problem with
        other terms gets its own, uncompiled).
    problem : NmpcProblem
        The declaration with its numbers, and the model's parameters.

    """

    def __init__(self, functions: NmpcFunctions, problem: NmpcProblem) -> None:
        self.problem = problem
        self.condensed = CondensedQp(problem)
        n = problem.horizon
        nu = 6 * n
        if problem.cost_terms == COST_TERMS:
            matrix, vector = functions.lq_matrix, functions.lq_vector
        else:
            matrix, vector = (
                lq_steps.backward_matrix_stage(problem.cost_terms),
                lq_steps.backward_vector_stage(problem.cost_terms),
            )
        # The Riccati recursion for the unbounded minimiser: its matrices over stages 1..N-1
        # (prepared), over stage 0, then its vectors and the forward pass.
        self.lq_matrices = BufferedFunction(_lq_matrix_pass(matrix, n - 1))
        self.lq_first = BufferedFunction(matrix)
        self.lq = BufferedFunction(_lq_solve(vector, functions.lq_forward, n))
        inner = problem.stage_weights(first=False, has_previous=True)
        self._first_weights = {has: problem.stage_weights(first=True, has_previous=has) for has in (True, False)}
        self.lq_matrices.input("w")[:] = inner[:, None]
        self.lq.input("w")[:] = np.column_stack([self._first_weights[True], *[inner] * (n - 1)])
        # The hard bounds: the forces' range as the QP's variable bounds, the others as rows.
        low, high = problem.force_range
        self._force_low, self._force_high = np.tile(low, n), np.tile(high, n)
        self._hard = [b for b in problem.hard_bounds if b.quantity != FORCES]
        self._soft = list(problem.soft_bounds)
        hard_rows = sum(n * b.size for b in self._hard)
        # Two QPs with the same objective: the tracking QP (the forces and their hard bounds) and
        # the full QP, which adds the soft bounds' rows and their slacks. Solved first, the
        # small one is the answer whenever it keeps every soft bound.
        self.qp_tracking = _dense_qp("nmpc_qp_tracking", nu, hard_rows)
        # The tracking QP is tried first with the forces' range alone, whose set-up multiplies no
        # rows; an answer that keeps the rows left out is the tracking QP's.
        self.qp_range = _dense_qp("nmpc_qp_range", nu, 0)
        for qp in (self.qp_tracking, self.qp_range):
            qp.input("lbx")[:, 0] = self._force_low
            qp.input("ubx")[:, 0] = self._force_high
        slack = problem.slack_weight.size
        self.qp = _dense_qp("nmpc_qp", nu + slack, hard_rows + sum(2 * n * b.size for b in self._soft))
        # Fixed parts of the full QP: each soft bound's slack columns, +s on its lower rows and
        # -s on its upper ones, the slack's weight T, and s >= 0.
        constraints, row, column = self.qp.input("a"), hard_rows, nu
        for bound in self._soft:
            block = np.tile(np.eye(bound.size), (n, 1))
            for sign in (1.0, -1.0):
                constraints[row : row + n * bound.size, column : column + bound.size] = sign * block
                row += n * bound.size
            column += bound.size
        self.qp.input("h")[nu:, nu:] = np.diag(problem.slack_weight)
        self.qp.input("lbx")[:, 0] = np.r_[self._force_low, np.zeros(slack)]
        self.qp.input("ubx")[:, 0] = np.r_[self._force_high, np.full(slack, np.inf)]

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
        n = self.problem.horizon
        terminal, previous = memory.terminal_weight, memory.previous_force
        values, gains, inverses = riccati or self.riccati_matrices(terminal, a_all[1:], b_all[1:])
        first = self.lq_first
        first.input("W")[:] = values[:, :18]
        first.input("A")[:] = a_all[0]
        first.input("B")[:] = b_all[0]
        first.input("w")[:, 0] = self._first_weights[previous is not None]
        first()
        lq = self.lq
        lq.input("w_after")[:12, 0] = -terminal @ target[-1]
        start = lq.input("z0")
        start[:12, 0] = x0
        start[12:, 0] = 0.0 if previous is None else previous
        value_after = lq.input("W")
        value_after[:, : 18 * (n - 1)] = values  # stage j's value after it is node j + 1's
        value_after[:, 18 * (n - 1) :] = 0.0
        value_after[:12, 18 * (n - 1) : 18 * (n - 1) + 12] = terminal
        gain, inverse = lq.input("K"), lq.input("H_inv")
        gain[:, :18], gain[:, 18:] = first.output("K"), gains
        inverse[:, :6], inverse[:, 6:] = first.output("H_inv"), inverses
        lq.input("A")[:] = a_all.transpose(1, 0, 2).reshape(12, 12 * n)
        lq.input("B")[:] = b_all.transpose(1, 0, 2).reshape(12, 6 * n)
        lq.input("c")[:] = affine.T
        lq.input("x_ref")[:, 1:] = target[:-1].T  # stage j carries node j's state cost (none at node 0)
        lq.input("u_s")[:] = hold.T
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
        condensed, previous = self.condensed, memory.previous_force
        plan, states, x_next = intervals.plan, intervals.states, intervals.ends
        a_all, b_all = memory.model_a, memory.model_b
        points = NodePoints(states[1:], intervals.lengths, intervals.leg_jacobians, memory.bias)
        interval_rows = {b: condensed.interval_rows(b, previous) for b in self.problem.bounds if not b.on_nodes}

        def kept(bounds: list, forces: np.ndarray, predicted: np.ndarray) -> bool:
            """Whether ``forces`` (6N) and the states they give at nodes 1..N keep ``bounds``."""
            return all(
                condensed.node_kept(b, predicted, points) if b.on_nodes else interval_rows[b].kept(forces)
                for b in bounds
            )

        def in_range(forces: np.ndarray) -> bool:
            return bool(np.all(self._force_low <= forces) and np.all(forces <= self._force_high))

        # While the platform tracks, no bound is active and the first stage is enough.
        affine = x_next - (a_all @ states[:-1, :, None] + b_all @ plan[:, :, None])[:, :, 0]
        unbounded, predicted = self.minimise_unbounded(
            memory, x0, a_all, b_all, affine, target, hold, intervals.riccati
        )
        if in_range(unbounded) and kept(self._hard, unbounded, predicted) and kept(self._soft, unbounded, predicted):
            return QpAnswer(unbounded, predicted)

        sensitivity, free = condense(a_all, b_all, plan, states, x_next, x0)
        hessian, gradient = condensed.objective(sensitivity, free, target, hold, memory.terminal_weight, previous)
        hard = [
            condensed.node_rows(b, sensitivity, free, points) if b.on_nodes else interval_rows[b] for b in self._hard
        ]
        forces = self._tracking_qp(hard, hessian, gradient, lambda f: kept(self._hard, f, free + sensitivity @ f))
        if forces is not None:
            predicted = free + sensitivity @ forces
            if kept(self._soft, forces, predicted):
                return QpAnswer(forces, predicted)

        soft = [
            condensed.node_rows(b, sensitivity, free, points) if b.on_nodes else interval_rows[b] for b in self._soft
        ]
        forces, why = self._full_qp(hard, soft, hessian, gradient)
        if forces is None:
            return QpAnswer(None, None, why)
        return QpAnswer(forces, free + sensitivity @ forces)

    def _tracking_qp(
        self, hard: list[BoundRows], hessian: np.ndarray, gradient: np.ndarray, keeps_rows: Callable[[np.ndarray], bool]
    ) -> np.ndarray | None:
        """The forces and their hard bounds: first with the forces' range alone, then with the rows if it breaks one."""
        in_range = self.qp_range
        in_range.input("h")[:] = hessian
        in_range.input("g")[:, 0] = gradient
        forces, _ = self.run_qp(in_range)
        if forces is not None and keeps_rows(forces):
            return forces
        tracking = self.qp_tracking
        tracking.input("h")[:] = hessian
        tracking.input("g")[:, 0] = gradient
        _set_rows(tracking, hard, 0, 6 * self.problem.horizon)
        return self.run_qp(tracking)[0]

    def _full_qp(
        self, hard: list[BoundRows], soft: list[BoundRows], hessian: np.ndarray, gradient: np.ndarray
    ) -> tuple[np.ndarray | None, str]:
        """The QP with the soft bounds (eq. 16, linearised) and their slacks as well."""
        nu = 6 * self.problem.horizon
        qp = self.qp
        row = _set_rows(qp, hard, 0, nu)
        for rows in soft:  # a lower block (+ slack) and an upper one (- slack), each bounded on one side
            row = _set_block(qp, row, nu, rows.rows, rows.lower - rows.offset, np.inf)
            row = _set_block(qp, row, nu, rows.rows, -np.inf, rows.upper - rows.offset)
        qp.input("h")[:nu, :nu] = hessian  # the slack block and the variable bounds are fixed in __init__
        qp.input("g")[:nu, 0] = gradient
        return self.run_qp(qp)

    def run_qp(self, qp: BufferedFunction) -> tuple[np.ndarray | None, str]:
        """Solve a QP whose data is set: its forces (clipped to their bounds), or None and why not."""
        nu = self._force_low.size
        try:
            qp()
        except RuntimeError as error:  # CasADi refuses an ill-posed QP (for example NaN data)
            return None, f"QP rejected: {str(error).splitlines()[-1]}"
        # The QP meets the bounds to its tolerance (1e-14 N); the applied forces meet them exactly.
        forces = np.clip(qp.output("x")[:nu, 0], self._force_low, self._force_high)
        stats = qp.stats()
        if not stats.get("success", False) or not np.all(np.isfinite(forces)):
            return None, f"QP failed ({stats.get('return_status', 'unknown')})"
        return forces, ""


def _set_block(
    qp: BufferedFunction, row: int, nu: int, matrix: np.ndarray, lower: np.ndarray | float, upper: np.ndarray | float
) -> int:
    """Rows ``lower <= matrix U <= upper`` of a QP's constraints from ``row`` on (the forces' columns); the next row."""
    count = matrix.shape[0]
    qp.input("a")[row : row + count, :nu] = matrix
    qp.input("lba")[row : row + count, 0] = lower
    qp.input("uba")[row : row + count, 0] = upper
    return row + count


def _set_rows(qp: BufferedFunction, bounds: list[BoundRows], row: int, nu: int) -> int:
    """Hard bounds' rows from ``row`` on; the next row."""
    for rows in bounds:
        row = _set_block(qp, row, nu, rows.rows, rows.lower - rows.offset, rows.upper - rows.offset)
    return row
