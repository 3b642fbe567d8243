"""The NMPC's QP with the states eliminated (condensing), read from the problem's declaration.

The states at nodes ``1..N`` are ``X = free + G U`` in the stacked forces ``U`` (6N)
(:func:`condense`). Each cost term of :mod:`nmpc_problem` then adds ``E^T W E`` and
``E^T W f`` to the Hessian and gradient of ``U^T H U + 2 g^T U``, with its quantity over the
horizon ``E U + f``; each bound gives rows ``lower - f <= E U <= upper - f``
(:class:`BoundRows`), widened by its slack where it is soft. The parts that depend on the
forces alone (the force and force-change terms, their rows) are made once per problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stewart_fmu.control.nmpc_problem import FORCE_SIZE, Bound, CostTerm, NmpcProblem


def condense(
    a_all: np.ndarray, b_all: np.ndarray, plan: np.ndarray, states: np.ndarray, ends: np.ndarray, x0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The states at nodes 1..N as ``X = free + G U`` in the stacked forces ``U`` (6N).

    From ``dx_{j+1} = A_j dx_j + B_j du_j + d_j``, ``dx_0 = x0 - states_0`` (the measured state
    off the first linearisation point, the predicted one), with the defects ``d_j`` (the end
    states less the next linearisation points). Returns ``G`` (N, 12, 6N) and ``free`` (N, 12).
    """
    n = plan.shape[0]
    nu = FORCE_SIZE * n
    defects = ends - states[1:]
    sensitivity = np.zeros((n, 12, nu))
    offset = np.zeros((n, 12))
    previous_g, previous_c = np.zeros((12, nu)), x0 - states[0]
    for j in range(n):
        previous_g = a_all[j] @ previous_g
        previous_g[:, 6 * j : 6 * j + 6] += b_all[j]
        previous_c = a_all[j] @ previous_c + defects[j]
        sensitivity[j], offset[j] = previous_g, previous_c
    return sensitivity, states[1:] + offset - sensitivity @ plan.ravel()


@dataclass(frozen=True)
class BoundRows:
    """One bound over the horizon as QP rows: ``lower <= E U + offset <= upper`` (stages x the bound's rows)."""

    bound: Bound
    rows: np.ndarray
    offset: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def kept(self, forces: np.ndarray) -> bool:
        """Whether ``forces`` (6N) keep the bound."""
        return _within(self.rows @ forces + self.offset, self.lower, self.upper)


def _within(value: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    return bool(np.all(lower <= value) and np.all(value <= upper))


@dataclass(frozen=True)
class NodePoints:
    """Where a step linearises its bounds on the state: the nodes' points, legs and the pose's bias."""

    states: np.ndarray
    """The linearisation points of nodes 1..N (N, 12)."""
    lengths: np.ndarray
    """Their leg lengths (N, 6) ..."""
    leg_jacobians: np.ndarray
    """... and the lengths' Jacobians ``dL/dq`` (N, 6, 6)."""
    bias: np.ndarray
    """The pose's bias (6): a bound on the state sees the pose with it."""


class CondensedQp:
    """The condensed objective and constraint rows of one problem (built per setting).

    Parameters
    ----------
    problem : NmpcProblem
        The declaration with its numbers.

    """

    def __init__(self, problem: NmpcProblem) -> None:
        self.problem = problem
        n = problem.horizon
        self._interval_terms = [
            (term, weight, *term.quantity.stacked(n))
            for term, weight in zip(problem.cost_terms, problem.term_weights, strict=True)
            if not term.quantity.on_state
        ]
        # sum E^T W E of the terms of the forces alone, with the first change weighted or free.
        self._force_hessian = {has: self._interval_hessian(has) for has in (True, False)}
        # Each bound on the forces over the horizon: its rows and range (they do not change).
        self._interval_bounds = {
            bound: (*bound.quantity.stacked(n), *(np.tile(v, n) for v in problem.limits(bound)))
            for bound in problem.bounds
            if not bound.on_nodes
        }

    def _interval_hessian(self, has_previous: bool) -> np.ndarray:
        total = None
        for term, weight, rows, _ in self._interval_terms:
            w = self._stacked_weight(term, weight, has_previous)
            part = rows.T @ (w[:, None] * rows)
            total = part if total is None else total + part
        nu = FORCE_SIZE * self.problem.horizon
        return np.zeros((nu, nu)) if total is None else total

    def _stacked_weight(self, term: CostTerm, weight: np.ndarray, has_previous: bool) -> np.ndarray:
        """A term's weight over the intervals; stage 0's left out for a term of the previous force without one."""
        w = np.tile(weight, self.problem.horizon)
        if term.quantity.on_previous and not has_previous:
            w[: term.quantity.size] = 0.0
        return w

    def objective(
        self,
        sensitivity: np.ndarray,
        free: np.ndarray,
        target: np.ndarray,
        hold: np.ndarray,
        terminal: np.ndarray,
        previous_force: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Hessian ``H`` and gradient ``g`` of the objective in the stacked forces ``U`` (6N).

        The predicted states are ``X_j = free_j + G_j U`` (``sensitivity`` G: N x 12 x 6N,
        ``free``: N x 12); ``target`` (N, 12) is the reference at nodes 1..N (the pose less
        the bias), ``hold`` (N, 6) the forces ``u_s``. The objective is ``U^T H U + 2 g^T U``
        plus a constant.
        """
        problem = self.problem
        tracked = problem.horizon - 1  # nodes 1..N-1 carry the stage cost, node N the terminal weight
        nu = FORCE_SIZE * problem.horizon
        hessian = gradient = None
        for term, weight in zip(problem.cost_terms, problem.term_weights, strict=True):
            if not term.quantity.on_state:
                continue
            c_x = term.quantity.c_x
            rows = (c_x @ sensitivity[:tracked]).reshape(-1, nu)
            reference = target[:tracked] if term.tracks else np.zeros_like(target[:tracked])
            residual = ((free[:tracked] - reference) @ c_x.T).ravel()
            w = np.tile(weight, tracked)
            h, g = rows.T @ (w[:, None] * rows), rows.T @ (w * residual)
            hessian, gradient = (h, g) if hessian is None else (hessian + h, gradient + g)
        if hessian is None:
            hessian, gradient = np.zeros((nu, nu)), np.zeros(nu)
        g_last = sensitivity[-1]
        hessian += g_last.T @ terminal @ g_last
        gradient -= g_last.T @ terminal @ (target[-1] - free[-1])
        for term, weight, rows, first in self._interval_terms:
            if term.tracks:
                aim = (hold @ term.quantity.c_u.T).ravel()
                gradient += rows.T @ (np.tile(weight, problem.horizon) * -aim)
            elif term.quantity.on_previous and previous_force is not None:
                offset = first @ previous_force  # stage 0's u_{-1} part: C_v u_prev
                gradient += rows.T @ (self._stacked_weight(term, weight, True) * offset)
        hessian += self._force_hessian[previous_force is not None]
        return hessian, gradient

    # -- the bounds ------------------------------------------------------------------------------
    def interval_rows(self, bound: Bound, previous_force: np.ndarray | None) -> BoundRows:
        """A bound on the forces over the intervals; one on the previous force is free at stage 0 without one."""
        rows, first, lower, upper = self._interval_bounds[bound]
        if previous_force is not None:
            return BoundRows(bound, rows, first @ previous_force, lower, upper)
        if bound.quantity.on_previous:
            lower, upper = lower.copy(), upper.copy()
            lower[: bound.size], upper[: bound.size] = -np.inf, np.inf
        return BoundRows(bound, rows, np.zeros(rows.shape[0]), lower, upper)

    def node_values(self, bound: Bound, states: np.ndarray, at: NodePoints) -> np.ndarray:
        """A bound's quantity at nodes 1..N for predicted ``states`` (N, 12): of the pose with the bias, or the legs.

        The leg lengths are linearised at the points ``at``.
        """
        if bound.quantity is None:
            return at.lengths + np.einsum("nij,nj->ni", at.leg_jacobians, states[:, :6] - at.states[:, :6])
        return (states + np.r_[at.bias, np.zeros(6)]) @ bound.quantity.c_x.T

    def node_kept(self, bound: Bound, states: np.ndarray, at: NodePoints) -> bool:
        """Whether predicted ``states`` (N, 12) keep a bound on the state."""
        low, high = self.problem.limits(bound)
        return _within(self.node_values(bound, states, at), low, high)

    def node_rows(self, bound: Bound, sensitivity: np.ndarray, free: np.ndarray, at: NodePoints) -> BoundRows:
        """A bound on the state at nodes 1..N, linearised, as rows in ``U`` for ``X = free + G U``."""
        nu = FORCE_SIZE * self.problem.horizon
        low, high = self.problem.limits(bound)
        if bound.quantity is None:
            rows = (at.leg_jacobians @ sensitivity[:, :6, :]).reshape(-1, nu)
        else:
            rows = (bound.quantity.c_x @ sensitivity).reshape(-1, nu)
        offset = self.node_values(bound, free, at).ravel()
        count = free.shape[0]
        return BoundRows(bound, rows, offset, np.tile(low, count), np.tile(high, count))
