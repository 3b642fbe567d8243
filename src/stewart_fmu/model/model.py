"""CasADi functions of the Stewart platform model, built once per :class:`StewartModel`.

Every function takes the parameter vector ``p`` (see :meth:`PlatformParameters.to_vector`) as
its last argument, so one set of functions serves any parameter values: a plant and an NMPC
prediction model with other parameters, or a tunable parameter changed mid-run.
"""

from __future__ import annotations

import functools

import casadi as ca

from stewart_fmu.model.dynamics import GEOMETRY_SIZE, DynamicsExpressions, dynamics_expressions, geometry_vector
from stewart_fmu.model.kinematics import ParameterView, base_joints, euler_angle_rates, platform_joints
from stewart_fmu.model.parameters import PlatformParameters


def cholesky_lower(matrix: ca.SX) -> list[list[ca.SX]]:
    """The lower Cholesky factor ``L`` (``matrix = L L^T``) of a symmetric positive definite matrix, unrolled.

    ``L[i][j]`` for ``j <= i`` (``None`` above the diagonal): a few hundred operations for 6x6,
    no symbolic inverse, and far cheaper to evaluate and differentiate than a general symbolic QR.
    """
    n = matrix.shape[0]
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        diagonal = matrix[j, j] - sum(lower[j][k] ** 2 for k in range(j))
        lower[j][j] = ca.sqrt(diagonal)
        for i in range(j + 1, n):
            lower[i][j] = (matrix[i, j] - sum(lower[i][k] * lower[j][k] for k in range(j))) / lower[j][j]
    return lower


def forward_substitution(lower: list[list[ca.SX]], rhs: ca.SX) -> list[ca.SX]:
    """``L^-1 rhs`` for a factor of :func:`cholesky_lower`, entry by entry."""
    forward = [None] * len(lower)
    for i in range(len(lower)):
        forward[i] = (rhs[i] - sum(lower[i][k] * forward[k] for k in range(i))) / lower[i][i]
    return forward


def backward_substitution(lower: list[list[ca.SX]], rhs: list[ca.SX]) -> list[ca.SX]:
    """``L^-T rhs`` for a factor of :func:`cholesky_lower`, entry by entry."""
    n = len(lower)
    solution = [None] * n
    for i in reversed(range(n)):
        solution[i] = (rhs[i] - sum(lower[k][i] * solution[k] for k in range(i + 1, n))) / lower[i][i]
    return solution


def solve_spd(matrix: ca.SX, rhs: ca.SX) -> ca.SX:
    """Solve ``matrix x = rhs`` for a symmetric positive definite matrix (:func:`cholesky_lower`)."""
    lower = cholesky_lower(matrix)
    return ca.vertcat(*backward_substitution(lower, forward_substitution(lower, rhs)))


def acceleration(terms: DynamicsExpressions, q: ca.SX, force: ca.SX, wrench: ca.SX) -> ca.SX:
    """``q''``, solved in the twist ``nu = E q'`` (dynamics.py).

    ``M_nu nu' = A F + w - bias``, then ``q'' = E^-1 (nu' - E' q')``: no ``E^T`` products, and
    ``M_nu`` is better conditioned than ``M = E^T M_nu E``.
    """
    twist_acceleration = solve_spd(terms.twist_mass, terms.leg_force_map @ force + wrench - terms.twist_bias)
    return acceleration_from_twist(terms, q, twist_acceleration)


def acceleration_from_twist(terms: DynamicsExpressions, q: ca.SX, twist_acceleration: ca.SX) -> ca.SX:
    """``q'' = E^-1 (nu' - E' q')`` from the twist's acceleration ``nu'`` (rad/s^2 and m/s^2)."""
    change = twist_acceleration - terms.twist_rate
    return ca.vertcat(change[0:3], euler_angle_rates(q, change[3:6]))


class StewartModel:
    """The model's CasADi functions (SX, built once in the constructor).

    Attributes
    ----------
    leg_vectors : casadi.Function
        ``(q, p) -> legs``: the vectors from base to platform joints, columns of 3x6 (m).
    joints : casadi.Function
        ``(q, p) -> (base, platform)``: the joint centres in {B}, columns of 3x6 (m).
    leg_lengths : casadi.Function
        ``(q, p) -> L`` (m): inverse kinematics.
    leg_jacobian : casadi.Function
        ``(q, p) -> J = dL/dq``.
    mass_matrix, coriolis, gravity, friction : casadi.Function
        ``M(q, p)``, ``N(q, q', p)``, ``G(q, p)``, ``Q_f(q, q', p)``.
    energy : casadi.Function
        ``(q, q', p) -> (K, U)`` (J).
    friction_power : casadi.Function
        ``(q, q', p) -> -q'^T Q_f`` (W).
    wrench_map : casadi.Function
        ``(q, p) -> E``: ``E^T w`` is the generalised force of a wrench ``w = [f; m]`` (N, N m)
        on the platform centre, in {B}; ``E q'`` is the centre's velocity and angular velocity.
    forward_dynamics : casadi.Function
        ``(q, q', F, w, p) -> q''`` under leg forces ``F`` and an external wrench ``w``.
    generalised_force : casadi.Function
        ``(q, q', q'', p) -> tau = M q'' + N + G + Q_f``, what ``J^T F + E^T w`` must be.
    ode : casadi.Function
        ``(x, F, p) -> x'`` without a wrench (the prediction models'; built at first use).
    geometry : casadi.Function
        ``p -> g``: what depends on the parameters alone (:func:`~stewart_fmu.model.dynamics.geometry_vector`).
    prepared_loaded_ode : casadi.Function
        ``(x, F, w, p, g) -> x'`` with ``x = [q; q']``, the wrench ``w`` and ``g = geometry(p)`` given, for an
        integrator that computes it once per step (built at first use).

    """

    n_params: int = len(PlatformParameters.names())
    FUNCTION_NAMES: tuple[str, ...] = (
        "leg_vectors",
        "joints",
        "leg_lengths",
        "leg_jacobian",
        "leg_rates",
        "mass_matrix",
        "coriolis",
        "gravity",
        "friction",
        "energy",
        "friction_power",
        "wrench_map",
        "forward_dynamics",
        "generalised_force",
        "geometry",
        "prepared_loaded_ode",
        "ode",
    )
    """Every function of the model, each by its attribute's name (also its name in a compiled library)."""

    def __init__(self) -> None:
        q = ca.SX.sym("q", 6)
        qd = ca.SX.sym("qd", 6)
        qdd = ca.SX.sym("qdd", 6)
        force = ca.SX.sym("F", 6)
        wrench = ca.SX.sym("w", 6)
        p = ca.SX.sym("p", self.n_params)
        terms = dynamics_expressions(q, qd, p)
        solved = acceleration(terms, q, force, wrench)
        needed = terms.mass_matrix @ qdd + terms.coriolis + terms.gravity + terms.friction

        base, top = base_joints(ParameterView(p)), platform_joints(q, ParameterView(p))
        self.leg_vectors = ca.Function("leg_vectors", [q, p], [top - base], ["q", "p"], ["legs"])
        self.joints = ca.Function("joints", [q, p], [base, top], ["q", "p"], ["base", "platform"])
        self.leg_lengths = ca.Function("leg_lengths", [q, p], [terms.leg_lengths], ["q", "p"], ["L"])
        self.leg_jacobian = ca.Function("leg_jacobian", [q, p], [terms.leg_jacobian], ["q", "p"], ["J"])
        self.leg_rates = ca.Function("leg_rates", [q, qd, p], [terms.leg_rates], ["q", "qd", "p"], ["dL"])
        self.mass_matrix = ca.Function("mass_matrix", [q, p], [terms.mass_matrix], ["q", "p"], ["M"])
        self.coriolis = ca.Function("coriolis", [q, qd, p], [terms.coriolis], ["q", "qd", "p"], ["N"])
        self.gravity = ca.Function("gravity", [q, p], [terms.gravity], ["q", "p"], ["G"])
        self.friction = ca.Function("friction", [q, qd, p], [terms.friction], ["q", "qd", "p"], ["Qf"])
        self.energy = ca.Function("energy", [q, qd, p], [terms.kinetic, terms.potential], ["q", "qd", "p"], ["K", "U"])
        self.friction_power = ca.Function("friction_power", [q, qd, p], [terms.friction_power], ["q", "qd", "p"], ["P"])
        self.wrench_map = ca.Function("wrench_map", [q, p], [terms.wrench_map], ["q", "p"], ["E"])
        self.forward_dynamics = ca.Function(
            "forward_dynamics", [q, qd, force, wrench, p], [solved], ["q", "qd", "F", "w", "p"], ["qdd"]
        )
        # J^T F + E^T w = M q'' + N + G + Q_f, solved for F numerically (J is a general 6x6 matrix).
        self.generalised_force = ca.Function(
            "generalised_force", [q, qd, qdd, p], [needed], ["q", "qd", "qdd", "p"], ["tau"]
        )
        self._ode_expressions = (ca.vertcat(q, qd), force, wrench, p, ca.vertcat(qd, solved))

    def all(self) -> list[ca.Function]:
        """The model's functions (:attr:`FUNCTION_NAMES`), for a compiled library that :meth:`load` reads."""
        return [getattr(self, name) for name in self.FUNCTION_NAMES]

    @classmethod
    def load(cls, library: str) -> StewartModel:
        """The model with every function loaded from a compiled library of :meth:`all` (RuntimeError if it cannot).

        No expression is built: a few milliseconds instead of the symbolic build's hundred, and
        no symbolic graph kept per instance (what an FMU made and freed in a loop would hold).
        """
        model = cls.__new__(cls)
        for name in cls.FUNCTION_NAMES:  # the cached properties' values too: they are never built
            model.__dict__[name] = ca.external(name, library)
        return model

    @functools.cached_property
    def geometry(self) -> ca.Function:
        """``p -> g`` (see the class)."""
        p = ca.SX.sym("p", self.n_params)
        return ca.Function("geometry", [p], [geometry_vector(p)], ["p"], ["g"])

    @functools.cached_property
    def prepared_loaded_ode(self) -> ca.Function:
        """``(x, F, w, p, g) -> x'`` (see the class), built at first use."""
        q, qd, p = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("p", self.n_params)
        force, wrench, geometry = ca.SX.sym("F", 6), ca.SX.sym("w", 6), ca.SX.sym("g", GEOMETRY_SIZE)
        xdot = ca.vertcat(qd, acceleration(dynamics_expressions(q, qd, p, geometry), q, force, wrench))
        return ca.Function(
            "prepared_loaded_ode",
            [ca.vertcat(q, qd), force, wrench, p, geometry],
            [ca.cse(xdot)],
            ["x", "F", "w", "p", "g"],
            ["xdot"],
        )

    @functools.cached_property
    def ode(self) -> ca.Function:
        """``(x, F, p) -> x'`` without an external wrench, built at first use."""
        x, force, wrench, p, xdot = self._ode_expressions
        unloaded = ca.substitute(xdot, wrench, ca.SX.zeros(6))
        return ca.Function("ode", [x, force, p], [ca.cse(unloaded)], ["x", "F", "p"], ["xdot"])
