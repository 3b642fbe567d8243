"""One stage of the Riccati recursion that minimises the NMPC's QP when no bound is active.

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

Both stages are CasADi functions, compiled with the NMPC's other functions and run over the
horizon with ``mapaccum`` (the backward pass is fed the stages in reverse order).
"""

from __future__ import annotations

import casadi as ca

from stewart_fmu.model.model import _solve_spd

STATE = 12
FORCES = 6
AUGMENTED = STATE + FORCES


def backward_stage() -> ca.Function:
    """``(W, w, A, B, c, t, on, u_s, q, r, s) -> (W_prev, w_prev, K, k)``: one stage backward.

    ``W`` (18x18) and ``w`` (18) are the value function after the stage; ``A`` (12x12), ``B``
    (12x6) and ``c`` (12) its affine dynamics; ``t`` (6) the pose target at the stage's node
    and ``on`` (1 or 0) whether that node carries the pose cost (not the measured node 0);
    ``u_s`` (6) the forces that hold the reference (N); ``q``, ``r``, ``s`` the diagonals of Q
    (1/m^2, 1/rad^2), R and S (1/N^2; s = 0 makes the change free). ``K`` (6x18) and ``k`` (6)
    give the stage's force, ``u = K z + k``.
    """
    value = ca.SX.sym("W", AUGMENTED, AUGMENTED)
    linear = ca.SX.sym("w", AUGMENTED)
    a = ca.SX.sym("A", STATE, STATE)
    b = ca.SX.sym("B", STATE, FORCES)
    c = ca.SX.sym("c", STATE)
    target = ca.SX.sym("t", FORCES)
    on = ca.SX.sym("on")
    hold = ca.SX.sym("u_s", FORCES)
    q, r, s = (ca.SX.sym(name, FORCES) for name in ("q", "r", "s"))

    # z_next = F z + G u + [c; 0]; F keeps the state part only (its zero blocks stay structural).
    dynamics = ca.diagcat(a, ca.SX(FORCES, FORCES))
    inputs = ca.vertcat(b, ca.SX.eye(FORCES))
    offset = ca.vertcat(c, ca.SX(FORCES, 1))
    pose_weight, force_weight, change_weight = ca.diag(on * q), ca.diag(r), ca.diag(s)
    # The stage cost in z and u: the pose at this node, (u - u_s)^T R (u - u_s), (u - v)^T S (u - v).
    cost_zz = ca.diagcat(pose_weight, ca.SX(6, 6), change_weight)
    cost_zu = ca.vertcat(ca.SX(STATE, FORCES), -change_weight)
    cost_uu = force_weight + change_weight
    cost_z = ca.vertcat(-pose_weight @ target, ca.SX(STATE, 1))
    cost_u = -force_weight @ hold

    value_inputs = value @ inputs
    after = value @ offset + linear
    h_uu = cost_uu + inputs.T @ value_inputs
    h_zu = cost_zu + dynamics.T @ value_inputs
    h_zz = cost_zz + dynamics.T @ value @ dynamics
    h_u = cost_u + inputs.T @ after
    h_z = cost_z + dynamics.T @ after
    # H_uu is positive definite (R > 0): an unrolled Cholesky solve per column.
    right = ca.horzcat(h_zu.T, h_u)
    solved = ca.horzcat(*[_solve_spd(h_uu, right[:, j]) for j in range(AUGMENTED + 1)])
    gain, feedforward = -solved[:, :AUGMENTED], -solved[:, AUGMENTED]
    previous_value = h_zz + h_zu @ gain
    previous_value = 0.5 * (previous_value + previous_value.T)  # symmetric to rounding
    previous_linear = h_z + h_zu @ feedforward
    return ca.Function(
        "nmpc_lq_backward",
        [value, linear, a, b, c, target, on, hold, q, r, s],
        ca.cse([previous_value, previous_linear, gain, feedforward]),
        ["W", "w", "A", "B", "c", "t", "on", "u_s", "q", "r", "s"],
        ["W_prev", "w_prev", "K", "k"],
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
