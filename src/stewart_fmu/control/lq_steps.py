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

The stages are CasADi functions, compiled with the NMPC's other functions and run over the
horizon with ``mapaccum`` (the backward passes are fed the stages in reverse order).
"""

from __future__ import annotations

import casadi as ca

from stewart_fmu.model.model import _solve_spd

STATE = 12
FORCES = 6
AUGMENTED = STATE + FORCES


def _augmented(a: ca.SX, b: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``z_next = F z + G u + [c; 0]``: ``F`` keeps the state part only (its zero blocks stay structural)."""
    return ca.diagcat(a, ca.SX(FORCES, FORCES)), ca.vertcat(b, ca.SX.eye(FORCES))


def backward_matrix_stage() -> ca.Function:
    """``(W, A, B, on, q, r, s) -> (W_prev, K, H_inv)``: one stage of the Riccati equation backward.

    ``W`` (18x18) is the quadratic part of the value function after the stage; ``A`` (12x12)
    and ``B`` (12x6) the stage's dynamics; ``on`` (1 or 0) whether the stage's node carries the
    pose cost (not the measured node 0); ``q``, ``r``, ``s`` the diagonals of Q (1/m^2,
    1/rad^2), R and S (1/N^2; s = 0 makes the change free). ``K`` (6x18) is the feedback gain,
    ``u = K z + k``, and ``H_inv`` (6x6) the inverse of the stage's Hessian in ``u``, which
    :func:`backward_vector_stage` needs. None of it depends on the targets, the forces that
    hold the reference or the offsets ``c``: it can be prepared before the measurement.
    """
    value = ca.SX.sym("W", AUGMENTED, AUGMENTED)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    on = ca.SX.sym("on")
    q, r, s = (ca.SX.sym(name, FORCES) for name in ("q", "r", "s"))
    dynamics, inputs = _augmented(a, b)
    change_weight = ca.diag(s)
    # The stage cost's quadratic part in z and u: the pose at this node, u^T R u, (u - v)^T S (u - v).
    cost_zz = ca.diagcat(ca.diag(on * q), ca.SX(6, 6), change_weight)
    cost_zu = ca.vertcat(ca.SX(STATE, FORCES), -change_weight)
    value_inputs = value @ inputs
    h_uu = ca.diag(r) + change_weight + inputs.T @ value_inputs
    h_zu = cost_zu + dynamics.T @ value_inputs
    h_zz = cost_zz + dynamics.T @ value @ dynamics
    # H_uu is positive definite (R > 0): an unrolled Cholesky solve per column.
    right = ca.horzcat(h_zu.T, ca.SX.eye(FORCES))
    solved = ca.horzcat(*[_solve_spd(h_uu, right[:, j]) for j in range(AUGMENTED + FORCES)])
    gain, inverse = -solved[:, :AUGMENTED], solved[:, AUGMENTED:]
    previous_value = h_zz + h_zu @ gain
    previous_value = 0.5 * (previous_value + previous_value.T)  # symmetric to rounding
    return ca.Function(
        "nmpc_lq_matrix",
        [value, a, b, on, q, r, s],
        ca.cse([previous_value, gain, 0.5 * (inverse + inverse.T)]),
        ["W", "A", "B", "on", "q", "r", "s"],
        ["W_prev", "K", "H_inv"],
    )


def backward_vector_stage() -> ca.Function:
    """``(w, W, K, H_inv, A, B, c, t, on, u_s, q, r) -> (w_prev, k)``: the value function's linear part backward.

    ``w`` (18) is the linear part of the value function after the stage and ``W``, ``K``,
    ``H_inv`` what :func:`backward_matrix_stage` gave for the stage; ``c`` (12) the stage's
    offset, ``t`` (6) the pose target at its node, ``u_s`` (6) the forces that hold the
    reference (N). ``k`` (6) is the stage's feedforward force. About a fifteenth of the
    matrix stage's operations.
    """
    linear = ca.SX.sym("w", AUGMENTED)
    value = ca.SX.sym("W", AUGMENTED, AUGMENTED)
    gain = ca.SX.sym("K", FORCES, AUGMENTED)
    inverse = ca.SX.sym("H_inv", FORCES, FORCES)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    c = ca.SX.sym("c", STATE)
    target = ca.SX.sym("t", FORCES)
    on = ca.SX.sym("on")
    hold = ca.SX.sym("u_s", FORCES)
    q, r = (ca.SX.sym(name, FORCES) for name in ("q", "r"))
    dynamics, inputs = _augmented(a, b)
    after = value[:, :STATE] @ c + linear
    h_u = -r * hold + inputs.T @ after
    h_z = ca.vertcat(-on * q * target, ca.SX(AUGMENTED - FORCES, 1)) + dynamics.T @ after
    feedforward = -inverse @ h_u
    # h_zu k = -h_zu H^-1 h_u = K^T h_u
    return ca.Function(
        "nmpc_lq_vector",
        [linear, value, gain, inverse, a, b, c, target, on, hold, q, r],
        ca.cse([h_z + gain.T @ h_u, feedforward]),
        ["w", "W", "K", "H_inv", "A", "B", "c", "t", "on", "u_s", "q", "r"],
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
