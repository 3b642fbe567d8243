"""CasADi functions of the NMPC's prediction model: one shooting interval and its sensitivities.

The prediction model is the Section 3 model itself (its own parameter vector). Each shooting
interval is one RK4 step of the ODE. Its sensitivities are built without differentiating
through the symbolic solve with ``M``: the residual ``R = J^T F - N - G - Q_f - M a`` is
differentiated with the acceleration ``a`` held, so ``d q''/d(x, u) = M^-1 dR/d(x, u)`` (about 8
ODE evaluations, where differentiating the RK4 step itself costs 100). The continuous Jacobian
at the interval's start is turned into the interval's transition matrices by the fourth-order
Taylor series, which is exactly RK4's transition for the frozen linearisation. The defects are
exact (the nonlinear RK4 step), so this inexact Jacobian changes the Gauss-Newton step only,
not the solution it converges to.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca

from stewart_fmu.control import lq_steps
from stewart_fmu.model.dynamics import dynamics_expressions
from stewart_fmu.model.model import StewartModel, _solve_spd

LIBRARY_NAME = "nmpc_functions"
"""Name of the compiled library."""
LIBRARY_FILE = f"{LIBRARY_NAME}.so"
"""Its file name in the NMPC FMU's resources."""


@dataclass(frozen=True)
class NmpcFunctions:
    """The NMPC's CasADi functions (uncompiled, or loaded from a compiled library).

    Attributes
    ----------
    stage : casadi.Function
        ``(x, u, p, h) -> (x_next, A, B)``: one RK4 interval of length ``h`` (s) with the
        forces ``u`` (N) held, and its transition matrices ``A`` (12x12) and ``B`` (12x6).
    interval : casadi.Function
        ``(x, u, p, h) -> x_next``: the same RK4 interval alone (a third of the cost).
    legs : casadi.Function
        ``(x, p) -> (L, J)``: leg lengths (m) and their Jacobian ``dL/dq`` (6x6).
    hold : casadi.Function
        ``(q, qd, qdd, p) -> F``: inverse dynamics, the forces (N) that give ``q''``.
    lq_matrix, lq_vector, lq_forward : casadi.Function
        One stage of the Riccati recursion that minimises the QP when no bound is active: the
        backward pass's matrices and vectors, and the forward pass
        (:mod:`stewart_fmu.control.lq_steps`).

    """

    stage: ca.Function
    interval: ca.Function
    legs: ca.Function
    hold: ca.Function
    lq_matrix: ca.Function
    lq_vector: ca.Function
    lq_forward: ca.Function

    def all(self) -> list[ca.Function]:
        """The functions (what goes into the compiled library), each named ``nmpc_<field>``."""
        return [getattr(self, field.name) for field in dataclasses.fields(self)]

    @classmethod
    def build(cls, model: StewartModel | None = None) -> NmpcFunctions:
        """Build the functions from the model's expressions (SX, and MX where they call the ODE)."""
        model = model or StewartModel()
        x = ca.SX.sym("x", 12)
        u = ca.SX.sym("u", 6)
        p = ca.SX.sym("p", model.n_params)
        h = ca.SX.sym("h")
        q, qd = x[:6], x[6:]

        held = ca.SX.sym("a", 6)
        terms = dynamics_expressions(q, qd, p)
        # M a as the momentum's (M q') derivative along a: M itself is costly to build and its
        # derivatives more (docs/design.md).
        inertial = ca.jtimes(ca.gradient(terms.kinetic, qd), qd, held)
        residual = terms.leg_jacobian.T @ u - terms.coriolis - terms.gravity - terms.friction - inertial
        d_residual = ca.jacobian(residual, ca.vertcat(x, u))
        d_acceleration = ca.horzcat(*[_solve_spd(terms.mass_matrix, d_residual[:, j]) for j in range(18)])
        continuous = ca.vertcat(ca.horzcat(ca.SX.zeros(6, 6), ca.SX.eye(6), ca.SX.zeros(6, 6)), d_acceleration)
        a_c, b_c = continuous[:, :12], continuous[:, 12:]
        # RK4's transition for the frozen linearisation: with S = sum_{k=1..4} h^k A^(k-1) / k!,
        # A_d = I + S A (exp(h A) to fourth order) and B_d = S B.
        eye = ca.SX.eye(12)
        power = eye
        series = ca.SX.zeros(12, 12)
        factor = 1.0
        for order in range(1, 5):
            series = series + h**order / factor * power
            power = power @ a_c
            factor *= order + 1
        # Common subexpression elimination: the same numbers, a third fewer instructions.
        linearise = ca.Function(
            "nmpc_linearise",
            [x, u, held, p, h],
            ca.cse([eye + series @ a_c, series @ b_c]),
            ["x", "u", "a", "p", "h"],
            ["A", "B"],
        )

        # The RK4 step calls the ODE four times rather than inlining it: its compiled code is a
        # quarter as long and each call reuses it (faster from a cold cache: docs/design.md).
        xm, um, pm, hm = ca.MX.sym("x", 12), ca.MX.sym("u", 6), ca.MX.sym("p", model.n_params), ca.MX.sym("h")
        k1 = model.ode(xm, um, pm)
        k2 = model.ode(xm + hm / 2 * k1, um, pm)
        k3 = model.ode(xm + hm / 2 * k2, um, pm)
        k4 = model.ode(xm + hm * k3, um, pm)
        x_next = xm + hm / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        names = ["x", "u", "p", "h"]
        interval = ca.Function("nmpc_interval", [xm, um, pm, hm], [x_next], names, ["x_next"])
        transition, input_matrix = linearise(xm, um, k1[6:], pm, hm)
        stage = ca.Function(
            "nmpc_stage", [xm, um, pm, hm], [x_next, transition, input_matrix], names, ["x_next", "A", "B"]
        )

        legs = ca.Function("nmpc_legs", [x, p], [terms.leg_lengths, terms.leg_jacobian], ["x", "p"], ["L", "J"])

        qdd = ca.SX.sym("qdd", 6)
        inertial = ca.jtimes(ca.gradient(terms.kinetic, qd), qd, qdd)  # M q'', as above
        needed = inertial + terms.coriolis + terms.gravity + terms.friction
        hold = ca.Function(
            "nmpc_hold",
            [q, qd, qdd, p],
            [ca.cse(ca.solve(terms.leg_jacobian.T, needed))],
            ["q", "qd", "qdd", "p"],
            ["F"],
        )
        return cls(
            stage=stage,
            interval=interval,
            legs=legs,
            hold=hold,
            lq_matrix=lq_steps.backward_matrix_stage(),
            lq_vector=lq_steps.backward_vector_stage(),
            lq_forward=lq_steps.forward_stage(),
        )

    @classmethod
    def load(cls, library: str) -> NmpcFunctions:
        """Load the functions from a compiled library (RuntimeError if it cannot)."""
        return cls(*(ca.external(f"nmpc_{field.name}", library) for field in dataclasses.fields(cls)))
