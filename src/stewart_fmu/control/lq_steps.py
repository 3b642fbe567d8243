"""The stages of the Riccati recursion that minimises the NMPC's QP when no bound is active.

The real-time iteration's QP, without its bounds, is a linear-quadratic problem over the
horizon: ``x_{j+1} = A_j x_j + B_j u_j + c_j`` with the cost of eq. 15 (the pose at nodes
``1..N-1`` weighted by Q, the whole state at node N by the terminal weight P, ``u_j - u_s,j`` by
R and the change ``u_j - u_{j-1}`` by S). Carrying the previous force in the state,
``z_j = [x_j; u_{j-1}]`` (18 entries), makes the change cost a stage cost, and dynamic
programming solves the problem in ``N`` small stages: a backward pass for the value function
``V_j(z) = z^T W_j z + 2 w_j^T z + const`` and the feedback ``u_j = K_j z_j + k_j``, then a
forward pass for the forces and the predicted states. This is the same minimiser as the
condensed QP's linear solve (a test compares them), in about a fifth of the operations, and it
needs no condensing: that is left to the steps in which a bound is active.

The backward pass is split in two. Its matrices ``W_j``, ``K_j`` (the Riccati equation) depend
only on the dynamics and the weights, so the real-time iteration prepares them before the
measurement; its vectors ``w_j``, ``k_j`` depend on the targets and the offsets and are left
to the feedback, at a fifteenth of the cost.

The stage cost is read from the problem's declaration (:mod:`nmpc_problem`): each cost term
``||C_x x + C_u u + C_v u_prev - target||^2_W`` adds its part to the stage's quadratic, so the
weights of every term of one stage come in as one vector ``w`` and the targets as the stage's
reference state and ``u_s``. The stages are CasADi functions, compiled with the NMPC's other
functions and run over the horizon with ``mapaccum`` (the backward passes are fed the stages
in reverse order).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from stewart_fmu.control.nmpc_problem import FORCE_SIZE, STATE_SIZE, CostTerm
from stewart_fmu.model.model import backward_substitution, cholesky_lower, forward_substitution

STATE = STATE_SIZE
FORCES = FORCE_SIZE
AUGMENTED = STATE + FORCES


def _augmented(a: ca.SX, b: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``z_next = F z + G u + [c; 0]``: ``F`` keeps the state part only (its zero blocks stay structural)."""
    return ca.diagcat(a, ca.SX(FORCES, FORCES)), ca.vertcat(b, ca.SX.eye(FORCES))


def _sparse(matrix: np.ndarray) -> ca.DM:
    """A constant matrix whose zeros are structural (so CasADi forms no product with them)."""
    return ca.sparsify(ca.DM(matrix))


def _term_maps(term: CostTerm) -> tuple[ca.DM, ca.DM]:
    """A term's map on ``z = [x; u_prev]`` and on ``u``: ``C_z = [C_x, C_v]`` (m x 18), ``C_u`` (m x 6)."""
    quantity = term.quantity
    return _sparse(np.hstack([quantity.c_x, quantity.c_v])), _sparse(quantity.c_u)


def weight_count(terms: Sequence[CostTerm]) -> int:
    """Entries of a stage's stacked weight vector ``w``: every term's rows."""
    return sum(term.quantity.size for term in terms)


def _split(weights: ca.SX, terms: Sequence[CostTerm]) -> list[ca.SX]:
    """``w`` cut into each term's weights."""
    parts, offset = [], 0
    for term in terms:
        parts.append(weights[offset : offset + term.quantity.size])
        offset += term.quantity.size
    return parts


def backward_matrix_stage(terms: Sequence[CostTerm]) -> ca.Function:
    """``(W, A, B, w) -> (W_prev, K, H_inv)``: one stage of the Riccati equation backward.

    ``W`` (18x18) is the quadratic part of the value function after the stage; ``A`` (12x12)
    and ``B`` (12x6) the stage's dynamics; ``w`` the weights of the cost ``terms`` at this
    stage, stacked in their order (zero where a term is left out: the measured node's, a free
    first change). ``K`` (6x18) is the feedback gain, ``u = K z + k``, and ``H_inv`` (6x6) the
    inverse of the stage's Hessian in ``u``, which :func:`backward_vector_stage` needs. None of
    it depends on the targets or the offsets ``c``: it can be prepared before the measurement.
    The terms' weights on ``u`` must make that Hessian positive definite (R > 0).
    """
    value = ca.SX.sym("W", AUGMENTED, AUGMENTED)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    weights = ca.SX.sym("w", weight_count(terms))
    dynamics, inputs = _augmented(a, b)
    # The stage cost's quadratic part in z and u, term by term, in the declaration's order.
    cost_zz, cost_zu, cost_uu = ca.SX(AUGMENTED, AUGMENTED), ca.SX(AUGMENTED, FORCES), ca.SX(FORCES, FORCES)
    for term, weight in zip(terms, _split(weights, terms), strict=True):
        on_z, on_u = _term_maps(term)
        weighted_z, weighted_u = ca.diag(weight) @ on_z, ca.diag(weight) @ on_u
        cost_zz += on_z.T @ weighted_z
        cost_zu += on_z.T @ weighted_u
        cost_uu += on_u.T @ weighted_u
    value_inputs = value @ inputs
    h_uu = cost_uu + inputs.T @ value_inputs
    h_zu = cost_zu + dynamics.T @ value_inputs
    value_dynamics = value @ dynamics
    # With h_uu = L L^T (unrolled Cholesky) and Y = L^-1 h_zu^T: K = -L^-T Y, and the value
    # function before the stage h_zz - Y^T Y and H^-1 = Z^T Z (Z = L^-1) are symmetric by
    # construction: one triangle of each is computed, a fifth fewer operations in all.
    lower = cholesky_lower(h_uu)
    reduced = [forward_substitution(lower, h_zu[i, :].T) for i in range(AUGMENTED)]  # Y's columns
    gain = -ca.horzcat(*[ca.vertcat(*backward_substitution(lower, column)) for column in reduced])
    unit = [forward_substitution(lower, ca.SX.eye(FORCES)[:, j]) for j in range(FORCES)]  # Z's columns
    previous_value = _symmetric_from_upper(
        AUGMENTED,
        lambda i, j: (
            cost_zz[i, j]
            + ca.dot(dynamics[:, i], value_dynamics[:, j])
            - sum(reduced[i][k] * reduced[j][k] for k in range(FORCES))
        ),
    )
    inverse = _symmetric_from_upper(FORCES, lambda i, j: sum(unit[i][k] * unit[j][k] for k in range(FORCES)))
    return ca.Function(
        "nmpc_lq_matrix",
        [value, a, b, weights],
        ca.cse([previous_value, gain, inverse]),
        ["W", "A", "B", "w"],
        ["W_prev", "K", "H_inv"],
    )


def _symmetric_from_upper(size: int, entry: Callable[[int, int], ca.SX]) -> ca.SX:
    """The dense symmetric ``size x size`` matrix whose entry ``(i, j)``, ``i <= j``, is ``entry(i, j)``."""
    matrix = ca.SX.zeros(size, size)
    for i in range(size):
        for j in range(i, size):
            matrix[i, j] = matrix[j, i] = entry(i, j)
    return matrix


def backward_vector_stage(terms: Sequence[CostTerm]) -> ca.Function:
    """``(w_after, W, K, H_inv, A, B, c, x_ref, u_s, w) -> (w_prev, k)``: the value function's linear part backward.

    ``w_after`` (18) is the linear part of the value function after the stage and ``W``, ``K``,
    ``H_inv`` what :func:`backward_matrix_stage` gave for the stage; ``c`` (12) the stage's
    offset; ``x_ref`` (12) the reference state at its node (the pose less the bias) and ``u_s``
    (6) the forces that hold the reference (N): each tracking term's target is its map of them;
    ``w`` the terms' weights as for the matrix stage. ``k`` (6) is the stage's feedforward
    force. About a fifteenth of the matrix stage's operations.
    """
    linear = ca.SX.sym("w_after", AUGMENTED)
    value = ca.SX.sym("W", AUGMENTED, AUGMENTED)
    gain = ca.SX.sym("K", FORCES, AUGMENTED)
    inverse = ca.SX.sym("H_inv", FORCES, FORCES)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    c = ca.SX.sym("c", STATE)
    reference = ca.SX.sym("x_ref", STATE)
    hold = ca.SX.sym("u_s", FORCES)
    weights = ca.SX.sym("w", weight_count(terms))
    dynamics, inputs = _augmented(a, b)
    # The stage cost's linear part: -C^T W target for each term that tracks the reference.
    cost_z, cost_u = ca.SX(AUGMENTED, 1), ca.SX(FORCES, 1)
    for term, weight in zip(terms, _split(weights, terms), strict=True):
        if not term.tracks:
            continue
        on_z, on_u = _term_maps(term)
        target = _sparse(term.quantity.c_x) @ reference + _sparse(term.quantity.c_u) @ hold
        weighted = weight * target
        cost_z += -(on_z.T @ weighted)
        cost_u += -(on_u.T @ weighted)
    after = value[:, :STATE] @ c + linear
    h_u = cost_u + inputs.T @ after
    h_z = cost_z + dynamics.T @ after
    feedforward = -inverse @ h_u
    # h_zu k = -h_zu H^-1 h_u = K^T h_u
    return ca.Function(
        "nmpc_lq_vector",
        [linear, value, gain, inverse, a, b, c, reference, hold, weights],
        ca.cse([h_z + gain.T @ h_u, feedforward]),
        ["w_after", "W", "K", "H_inv", "A", "B", "c", "x_ref", "u_s", "w"],
        ["w_prev", "k"],
    )


def forward_stage() -> ca.Function:
    """``(z, K, k, A, B, c) -> (z_next, u)``: one stage forward, ``z = [x; u_prev]``."""
    z = ca.SX.sym("z", AUGMENTED)
    gain = ca.SX.sym("K", FORCES, AUGMENTED)
    feedforward = ca.SX.sym("k", FORCES)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    c = ca.SX.sym("c", STATE)
    force = gain @ z + feedforward
    z_next = ca.vertcat(a @ z[:STATE] + b @ force + c, force)
    return ca.Function(
        "nmpc_lq_forward",
        [z, gain, feedforward, a, b, c],
        [z_next, force],
        ["z", "K", "k", "A", "B", "c"],
        ["z_next", "u"],
    )
