"""The improved Lagrangian dynamics of the Stewart platform (the paper's eqs. 6-11, SPEC.md 3).

``M(q) q'' + N(q, q') + G(q) + Q_f(q, q') = J(q)^T F``

The kinetic energy ``K`` of the platform and of all twelve pods, pod spin included, and the
potential energy ``U`` are CasADi expressions in ``(q, q')``; ``M``, ``N`` and ``G`` follow by
automatic differentiation, exactly as eqs. 8-11 state them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from stewart_fmu.model.friction import friction_terms
from stewart_fmu.model.kinematics import (
    LegKinematics,
    ParameterView,
    leg_kinematics,
    platform_angular_velocity,
    rotation_matrix,
)


@dataclass(frozen=True)
class DynamicsExpressions:
    """Symbolic terms of the equations of motion at ``(q, q')`` for parameters ``p``.

    Attributes
    ----------
    kinetic, potential : casadi.SX
        ``K`` and ``U`` (J).
    mass_matrix : casadi.SX
        ``M = d2K/dq'2`` (6x6, SI units of the pose coordinates).
    coriolis : casadi.SX
        ``N = (dM/dt) q' - dK/dq`` (eq. 10).
    gravity : casadi.SX
        ``G = dU/dq`` (eq. 11).
    friction : casadi.SX
        Generalised friction force ``Q_f`` (on the left-hand side).
    friction_power : casadi.SX
        Power of the friction forces, ``-q'^T Q_f`` (W); never positive.
    leg_jacobian : casadi.SX
        ``J = dL/dq`` (6x6).
    leg_rates : casadi.SX
        ``L' = J q'`` (m/s).

    """

    kinetic: ca.SX
    potential: ca.SX
    mass_matrix: ca.SX
    coriolis: ca.SX
    gravity: ca.SX
    friction: ca.SX
    friction_power: ca.SX
    leg_lengths: ca.SX
    leg_jacobian: ca.SX
    leg_rates: ca.SX


def _pod_rotational_energy(omega: ca.SX, axis: ca.SX, p: ParameterView) -> ca.SX:
    """Rotational energy of one pod: ``I_world = I_t (1 - n n^T) + I_a n n^T``."""
    spin = ca.dot(omega, axis)
    return 0.5 * (p.I_pod_transverse * (ca.dot(omega, omega) - spin**2) + p.I_pod_axial * spin**2)


def energies(q: ca.SX, qd: ca.SX, p: ParameterView, legs: list[LegKinematics]) -> tuple[ca.SX, ca.SX]:
    """Kinetic and potential energy ``(K, U)`` (J) of the platform and the twelve pods."""
    rotation = rotation_matrix(q[3], q[4], q[5])
    omega_body = rotation.T @ platform_angular_velocity(q, qd)
    inertia = ca.diag(ca.vertcat(p.I_platform_xx, p.I_platform_yy, p.I_platform_zz))
    velocity = qd[0:3]
    kinetic = 0.5 * p.m_platform * ca.dot(velocity, velocity) + 0.5 * ca.dot(omega_body, inertia @ omega_body)
    potential = p.m_platform * p.gravity * q[2]
    for leg in legs:
        lower = leg.base_joint + p.d_lower_pod * leg.direction
        upper = leg.platform_joint - p.d_upper_pod * leg.direction
        for mass, centre in ((p.m_lower_pod, lower), (p.m_upper_pod, upper)):
            v = ca.jtimes(centre, q, qd)
            kinetic += 0.5 * mass * ca.dot(v, v) + _pod_rotational_energy(leg.pod_angular_velocity, leg.direction, p)
            potential += mass * p.gravity * centre[2]
    return kinetic, potential


def dynamics_expressions(q: ca.SX, qd: ca.SX, pvec: ca.SX) -> DynamicsExpressions:
    """All terms of the equations of motion, by the Lagrange method.

    Parameters
    ----------
    q, qd : casadi.SX
        Pose ``[x, y, z, roll, pitch, yaw]`` (m, rad) and its rates (m/s, rad/s), 6x1 each.
    pvec : casadi.SX
        Parameter vector in the order of :meth:`PlatformParameters.names`.

    """
    p = ParameterView(pvec)
    legs = leg_kinematics(q, qd, p)
    kinetic, potential = energies(q, qd, p, legs)
    momentum = ca.gradient(kinetic, qd)
    mass_matrix = ca.jacobian(momentum, qd)
    mass_matrix = 0.5 * (mass_matrix + mass_matrix.T)  # exact already; this makes it symmetric to the bit
    # Eq. 10: N = sum_jn q'_j q'_n dM_kj/dq_n - 1/2 sum_jn q'_j q'_n dM_nj/dq_k = (dM/dt) q' - dK/dq.
    # K is quadratic in q', so the momentum dK/dq' is M q' and (dM/dt) q' is its derivative
    # along q' with q' held: the same numbers as differentiating M, for a quarter of the
    # operations (43 000 -> 10 000; the ODE 61 000 -> 38 000).
    coriolis = ca.jtimes(momentum, q, qd) - ca.gradient(kinetic, q)
    gravity = ca.gradient(potential, q)
    lengths = ca.vertcat(*[leg.length for leg in legs])
    jacobian = ca.jacobian(lengths, q)
    leg_rates = jacobian @ qd
    friction = friction_terms(q, qd, p, legs, leg_rates)
    return DynamicsExpressions(
        kinetic=kinetic,
        potential=potential,
        mass_matrix=mass_matrix,
        coriolis=coriolis,
        gravity=gravity,
        friction=friction,
        friction_power=-ca.dot(qd, friction),
        leg_lengths=lengths,
        leg_jacobian=jacobian,
        leg_rates=leg_rates,
    )
