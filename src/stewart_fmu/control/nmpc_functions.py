"""CasADi functions of the NMPC's prediction model: one shooting interval and its sensitivities.

The prediction model is the Section 3 model itself (its own parameter vector). Each shooting
interval is one RK4 step of the ODE. Its sensitivities are built without differentiating
through the symbolic solve with the mass matrix, in the twist ``nu = E q'`` where the ODE solves
(``M_nu nu' = A F - b``, ``q'' = g(q, q', nu')``): the residual ``R = A F - b - M_nu nu'`` is
differentiated with ``nu'`` held, so ``d nu'/d(x, u) = M_nu^-1 dR/d(x, u)`` and ``d q''/d(x, u)``
follows by the chain rule through ``g`` (about 8 ODE evaluations, where differentiating the RK4
step itself costs 100; the same residual in ``q`` costs twice as much). The continuous Jacobian
at the interval's start is turned into the interval's transition matrices by the fourth-order
Taylor series, which is exactly RK4's transition for the frozen linearisation. The defects are
exact (the nonlinear RK4 step), so the plan stays feasible; but the inexact Jacobian moves the
point the iteration converges to away from the optimum, by up to a few newtons in a step that
starts from rest (where friction's ``tanh`` bends the dynamics within an interval). A converged
solve (a first step) therefore uses ``exact_stage``: the chain rule through RK4's four slopes,
with the ODE's Jacobian at each (four of those and the ODE's four evaluations).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca

from stewart_fmu.control import lq_steps
from stewart_fmu.control.nmpc_problem import COST_TERMS
from stewart_fmu.model.dynamics import GEOMETRY_SIZE, DynamicsExpressions, dynamics_expressions, model_vector
from stewart_fmu.model.model import StewartModel, acceleration, acceleration_from_twist, solve_spd

LIBRARY_NAME = "nmpc_functions"
"""Name of the compiled library."""
LIBRARY_FILE = f"{LIBRARY_NAME}.so"
"""Its file name in the NMPC FMU's resources."""


@dataclass(frozen=True)
class NmpcFunctions:
    """The NMPC's CasADi functions (uncompiled, or loaded from a compiled library).

    Attributes
    ----------
    model_vector : casadi.Function
        ``p -> m``: the model vector every other function takes, the platform parameters ``p``
        with what depends on them alone (:func:`~stewart_fmu.model.dynamics.model_vector`: joint
        positions and frames), made once per set of parameters rather than in every call.
    stage : casadi.Function
        ``(x, u, m, h) -> (x_next, A, B)``: one RK4 interval of length ``h`` (s) with the
        forces ``u`` (N) held, and its transition matrices ``A`` (12x12) and ``B`` (12x6).
    exact_stage : casadi.Function
        The same as ``stage`` with RK4's own transition matrices (the chain rule through its
        four slopes, from the ODE's Jacobian at each): about three times the cost, and what a
        converged solve needs, since the frozen ones move the optimum.
    interval : casadi.Function
        ``(x, u, m, h) -> x_next``: the same RK4 interval alone (a third of the cost).
    legs : casadi.Function
        ``(x, m) -> (L, J)``: leg lengths (m) and their Jacobian ``dL/dq`` (6x6).
    hold : casadi.Function
        ``(q, qd, qdd, m) -> F``: inverse dynamics, the forces (N) that give ``q''``.
    lq_matrix, lq_vector, lq_forward : casadi.Function
        One stage of the Riccati recursion that minimises the QP when no bound is active: the
        backward pass's matrices and vectors, and the forward pass
        (:mod:`stewart_fmu.control.lq_steps`).

    """

    stage: ca.Function
    exact_stage: ca.Function
    interval: ca.Function
    legs: ca.Function
    hold: ca.Function
    lq_matrix: ca.Function
    lq_vector: ca.Function
    lq_forward: ca.Function
    model_vector: ca.Function

    def all(self) -> list[ca.Function]:
        """The functions (what goes into the compiled library), each named ``nmpc_<field>``."""
        return [getattr(self, field.name) for field in dataclasses.fields(self)]

    @classmethod
    def build(cls, model: StewartModel | None = None) -> NmpcFunctions:
        """Build the functions from the model's expressions (SX, and MX where they call the ODE)."""
        model = model or StewartModel()
        n_params = model.n_params
        x = ca.SX.sym("x", 12)
        u = ca.SX.sym("u", 6)
        m = ca.SX.sym("m", n_params + GEOMETRY_SIZE)  # the model vector: parameters and geometry
        q, qd = x[:6], x[6:]

        held = ca.SX.sym("a", 6)
        terms = dynamics_expressions(q, qd, m[:n_params], m[n_params:])
        d_acceleration = _held_acceleration_jacobian(terms, q, ca.vertcat(x, u), u, held)
        continuous = ca.vertcat(ca.horzcat(ca.SX.zeros(6, 6), ca.SX.eye(6), ca.SX.zeros(6, 6)), d_acceleration)
        a_c, b_c = continuous[:, :12], continuous[:, 12:]
        # The ODE's Jacobian (exact where the held acceleration is the ODE's); common
        # subexpression elimination: the same numbers, a third fewer instructions.
        ode_jacobian = ca.Function(
            "nmpc_ode_jacobian", [x, u, held, m], ca.cse([a_c, b_c]), ["x", "u", "a", "m"], ["A", "B"]
        )
        # The RK4 step calls the ODE four times rather than inlining it: its compiled code is a
        # quarter as long and each call reuses it (faster from a cold cache: docs/design.md).
        ode = ca.Function(
            "nmpc_ode",
            [x, u, m],
            [ca.cse(ca.vertcat(qd, acceleration(terms, q, u, ca.SX.zeros(6))))],
            ["x", "F", "m"],
            ["xdot"],
        )
        xm, um, pm, hm = ca.MX.sym("x", 12), ca.MX.sym("u", 6), ca.MX.sym("m", m.numel()), ca.MX.sym("h")
        k1 = ode(xm, um, pm)
        k2 = ode(xm + hm / 2 * k1, um, pm)
        k3 = ode(xm + hm / 2 * k2, um, pm)
        k4 = ode(xm + hm * k3, um, pm)
        x_next = xm + hm / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        names = ["x", "u", "m", "h"]
        interval = ca.Function("nmpc_interval", [xm, um, pm, hm], [x_next], names, ["x_next"])
        transition, input_matrix = _frozen_transition(*ode_jacobian(xm, um, k1[6:], pm), hm)
        stage = ca.Function(
            "nmpc_stage", [xm, um, pm, hm], [x_next, transition, input_matrix], names, ["x_next", "A", "B"]
        )

        exact_stage = _exact_stage(ode, ode_jacobian, names)

        legs = ca.Function("nmpc_legs", [x, m], [terms.leg_lengths, terms.leg_jacobian], ["x", "m"], ["L", "J"])

        qdd = ca.SX.sym("qdd", 6)
        # A F = M_nu nu' + b in the twist, nu' = E q'' + E' q': J^T F = E^T A F with E invertible,
        # so the same forces as solving J^T F = M q'' + N + G + Q_f, in two fifths fewer operations.
        wrench = terms.twist_mass @ (terms.wrench_map @ qdd + terms.twist_rate) + terms.twist_bias
        hold = ca.Function(
            "nmpc_hold",
            [q, qd, qdd, m],
            [ca.cse(ca.solve(terms.leg_force_map, wrench))],
            ["q", "qd", "qdd", "m"],
            ["F"],
        )
        parameters = ca.SX.sym("p", n_params)
        return cls(
            stage=stage,
            exact_stage=exact_stage,
            interval=interval,
            legs=legs,
            hold=hold,
            lq_matrix=lq_steps.backward_matrix_stage(COST_TERMS),
            lq_vector=lq_steps.backward_vector_stage(COST_TERMS),
            lq_forward=lq_steps.forward_stage(),
            model_vector=ca.Function("nmpc_model_vector", [parameters], [model_vector(parameters)], ["p"], ["m"]),
        )

    @classmethod
    def load(cls, library: str) -> NmpcFunctions:
        """Load the functions from a compiled library (RuntimeError if it cannot)."""
        return cls(*(ca.external(f"nmpc_{field.name}", library) for field in dataclasses.fields(cls)))


def _held_acceleration_jacobian(
    terms: DynamicsExpressions, q: ca.SX, arguments: ca.SX, force: ca.SX, acceleration: ca.SX
) -> ca.SX:
    """``d q''/d arguments`` (6 rows) where the ODE's acceleration is ``acceleration`` (``q''``).

    The twist acceleration ``nu' = E q'' + E' q'`` is held while the residual ``A F - b - M_nu nu'``
    is differentiated (``M_nu`` itself is never differentiated), then substituted.
    """
    twist_acceleration = ca.SX.sym("nu_dot", 6)
    residual = terms.leg_force_map @ force - terms.twist_bias - terms.twist_mass @ twist_acceleration
    d_residual = ca.jacobian(residual, arguments)
    d_twist = ca.horzcat(*[solve_spd(terms.twist_mass, d_residual[:, j]) for j in range(arguments.numel())])
    in_q = acceleration_from_twist(terms, q, twist_acceleration)
    jacobian = ca.jacobian(in_q, arguments) + ca.jacobian(in_q, twist_acceleration) @ d_twist
    held = terms.wrench_map @ acceleration + terms.twist_rate
    return ca.substitute(jacobian, twist_acceleration, held)


def _frozen_transition(a_c: ca.MX, b_c: ca.MX, h: ca.MX) -> tuple[ca.MX, ca.MX]:
    """RK4's transition matrices for the ODE linearised at the interval's start and frozen.

    With ``S = sum_{k=1..4} h^k A_c^(k-1) / k!``, ``A_d = I + S A_c`` (``exp(h A_c)`` to fourth
    order) and ``B_d = S B_c``.
    """
    power, series, factor = ca.MX.eye(12), ca.MX.zeros(12, 12), 1.0
    for order in range(1, 5):
        series = series + h**order / factor * power
        power = power @ a_c
        factor *= order + 1
    return ca.MX.eye(12) + series @ a_c, series @ b_c


def _exact_stage(ode: ca.Function, ode_jacobian: ca.Function, names: list[str]) -> ca.Function:
    """``(x, u, m, h) -> (x_next, A, B)``: one RK4 interval and its exact transition matrices.

    Each slope ``k_i = f(x_i, u)`` has the derivative ``J(x_i) dx_i/d(x, u)`` plus ``[0, B_c(x_i)]``
    with ``J = [A_c, B_c]`` the ODE's Jacobian at its stage state ``x_i``.
    """
    x, u, m, h = ca.MX.sym("x", 12), ca.MX.sym("u", 6), ca.MX.sym("m", ode.size1_in(2)), ca.MX.sym("h")
    start = ca.horzcat(ca.MX.eye(12), ca.MX.zeros(12, 6))  # d x / d(x, u)
    slopes, derivatives = [], []
    stage_state, stage_derivative = x, start
    for weight in (0.5, 0.5, 1.0, None):
        slope = ode(stage_state, u, m)
        a_c, b_c = ode_jacobian(stage_state, u, slope[6:], m)
        derivative = a_c @ stage_derivative + ca.horzcat(ca.MX.zeros(12, 12), b_c)
        slopes.append(slope)
        derivatives.append(derivative)
        if weight is not None:
            stage_state = x + weight * h * slope
            stage_derivative = start + weight * h * derivative
    x_next = x + h / 6 * (slopes[0] + 2 * slopes[1] + 2 * slopes[2] + slopes[3])
    total = start + h / 6 * (derivatives[0] + 2 * derivatives[1] + 2 * derivatives[2] + derivatives[3])
    return ca.Function(
        "nmpc_exact_stage", [x, u, m, h], [x_next, total[:, :12], total[:, 12:]], names, ["x_next", "A", "B"]
    )
