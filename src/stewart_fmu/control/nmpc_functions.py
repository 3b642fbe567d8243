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

from dataclasses import dataclass

import casadi as ca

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
    legs : casadi.Function
        ``(x, p) -> (L, J)``: leg lengths (m) and their Jacobian ``dL/dq`` (6x6).
    hold : casadi.Function
        ``(q, qd, qdd, p) -> F``: inverse dynamics, the forces (N) that give ``q''``.

    """

    stage: ca.Function
    legs: ca.Function
    hold: ca.Function

    def all(self) -> list[ca.Function]:
        """The three functions (what goes into the compiled library)."""
        return [self.stage, self.legs, self.hold]

    @classmethod
    def build(cls, model: StewartModel | None = None) -> NmpcFunctions:
        """Build the SX functions from the model's expressions."""
        model = model or StewartModel()
        x = ca.SX.sym("x", 12)
        u = ca.SX.sym("u", 6)
        p = ca.SX.sym("p", model.n_params)
        h = ca.SX.sym("h")
        q, qd = x[:6], x[6:]

        k1 = model.ode(x, u, p)
        k2 = model.ode(x + h / 2 * k1, u, p)
        k3 = model.ode(x + h / 2 * k2, u, p)
        k4 = model.ode(x + h * k3, u, p)
        x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        held = ca.SX.sym("a", 6)
        terms = dynamics_expressions(q, qd, p)
        residual = terms.leg_jacobian.T @ u - terms.coriolis - terms.gravity - terms.friction
        residual = residual - terms.mass_matrix @ held
        sensitivity = ca.Function(
            "sensitivity", [x, u, held, p], [terms.mass_matrix, ca.jacobian(residual, ca.vertcat(x, u))]
        )
        mass, d_residual = sensitivity(x, u, k1[6:], p)
        d_acceleration = ca.horzcat(*[_solve_spd(mass, d_residual[:, j]) for j in range(18)])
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
        transition = eye + series @ a_c
        input_matrix = series @ b_c
        # Common subexpression elimination: 763 000 -> 559 000 instructions (the same numbers).
        stage = ca.Function(
            "nmpc_stage",
            [x, u, p, h],
            ca.cse([x_next, transition, input_matrix]),
            ["x", "u", "p", "h"],
            ["x_next", "A", "B"],
        )

        legs = ca.Function("nmpc_legs", [x, p], [terms.leg_lengths, terms.leg_jacobian], ["x", "p"], ["L", "J"])

        qdd = ca.SX.sym("qdd", 6)
        needed = terms.mass_matrix @ qdd + terms.coriolis + terms.gravity + terms.friction
        hold = ca.Function(
            "nmpc_hold", [q, qd, qdd, p], [ca.solve(terms.leg_jacobian.T, needed)], ["q", "qd", "qdd", "p"], ["F"]
        )
        return cls(stage=stage, legs=legs, hold=hold)

    @classmethod
    def load(cls, library: str) -> NmpcFunctions:
        """Load the three functions from a compiled library (RuntimeError if it cannot)."""
        return cls(*(ca.external(name, library) for name in ("nmpc_stage", "nmpc_legs", "nmpc_hold")))
