"""The improved Lagrangian dynamics of the Stewart platform (the paper's eqs. 6-11, SPEC.md 3).

``M(q) q'' + N(q, q') + G(q) + Q_f(q, q') = J(q)^T F + E(q)^T w``

``w = [f; m]`` is an external wrench on the platform (N, N m), in {B}, at the platform centre;
``E`` maps the pose rates to the centre's velocity and the platform's angular velocity in {B}
(``[v; omega] = E q'``), so ``E^T w`` is the wrench's generalised force by virtual work.

The kinetic energy ``K`` of the platform and of all twelve pods, pod spin included, and the
potential energy ``U`` are CasADi expressions in ``(q, q')``; ``G = dU/dq`` (eq. 11) follows by
automatic differentiation. ``M = d2K/dq'2`` (eq. 9) and ``N`` (eq. 10) are evaluated body by
body, as the same numbers for less arithmetic: for rigid bodies Lagrange's equations of this
``K`` are Kane's, so ``M q'' + N = sum m J^T a + W^T (I alpha + w x I w)`` over the bodies, with
the centre's acceleration ``a`` and the angular acceleration ``alpha`` (tests compare both with
eqs. 9-10 by automatic differentiation of ``K``, to 1e-12).
"""

from __future__ import annotations

from collections.abc import Callable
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
    wrench_map : casadi.SX
        ``E`` (6x6) with ``[v; omega] = E q'``: the centre's velocity and the angular velocity
        in {B}; an external wrench ``w`` at the centre adds ``E^T w`` to the generalised forces.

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
    wrench_map: ca.SX


@dataclass(frozen=True)
class Body:
    """One rigid body of the platform model: the platform or one of the twelve pods.

    Attributes
    ----------
    mass : casadi.SX
        Mass (kg).
    centre : casadi.SX
        Centre of mass in {B} (m), a function of ``q``.
    angular_velocity : casadi.SX
        Angular velocity (rad/s), linear in ``q'``, in the frame of the inertia.
    inertia_times : callable
        ``w -> I w``: the inertia tensor about the centre of mass (kg m^2) times a vector or
        the columns of a matrix, without forming ``I`` (cheaper for the pods' axisymmetric one).
    translation, rotation : casadi.SX
        The velocity Jacobians ``J = d centre/dq`` and ``W = d angular_velocity/dq'`` (3x6): the
        centre's velocity is ``J q'``, the angular velocity ``W q'``.

    """

    mass: ca.SX
    centre: ca.SX
    angular_velocity: ca.SX
    inertia_times: Callable[[ca.SX], ca.SX]
    translation: ca.SX
    rotation: ca.SX


def _body(
    q: ca.SX, qd: ca.SX, mass: ca.SX, centre: ca.SX, angular_velocity: ca.SX, inertia_times: Callable[[ca.SX], ca.SX]
) -> Body:
    """A :class:`Body` with its velocity Jacobians, built once for the mass matrix and ``N``."""
    return Body(
        mass, centre, angular_velocity, inertia_times, ca.jacobian(centre, q), ca.jacobian(angular_velocity, qd)
    )


def bodies(q: ca.SX, qd: ca.SX, p: ParameterView, legs: list[LegKinematics]) -> list[Body]:
    """The platform (in its body frame) and the twelve pods (in {B}, pod spin included)."""
    rotation = rotation_matrix(q[3], q[4], q[5])
    principal = ca.vertcat(p.I_platform_xx, p.I_platform_yy, p.I_platform_zz)
    platform = _body(
        q,
        qd,
        p.m_platform,
        q[0:3],
        rotation.T @ platform_angular_velocity(q, qd),
        lambda w: ca.repmat(principal, 1, w.shape[1]) * w,
    )
    pods = []
    for leg in legs:
        n = leg.direction

        def pod_inertia_times(w: ca.SX, n: ca.SX = n) -> ca.SX:
            # I = I_t (1 - n n^T) + I_a n n^T: transverse about any axis across the leg, axial along it.
            return p.I_pod_transverse * w + (p.I_pod_axial - p.I_pod_transverse) * n @ (n.T @ w)

        lower = leg.base_joint + p.d_lower_pod * n
        upper = leg.platform_joint - p.d_upper_pod * n
        pods += [_body(q, qd, p.m_lower_pod, lower, leg.pod_angular_velocity, pod_inertia_times)]
        pods += [_body(q, qd, p.m_upper_pod, upper, leg.pod_angular_velocity, pod_inertia_times)]
    return [platform, *pods]


def energies(q: ca.SX, qd: ca.SX, p: ParameterView, parts: list[Body]) -> tuple[ca.SX, ca.SX]:
    """Kinetic and potential energy ``(K, U)`` (J) of the bodies (:func:`bodies`)."""
    kinetic, potential = 0, 0
    for body in parts:
        v = ca.jtimes(body.centre, q, qd)
        omega = body.angular_velocity
        kinetic += 0.5 * body.mass * ca.dot(v, v) + 0.5 * ca.dot(omega, body.inertia_times(omega))
        potential += body.mass * p.gravity * body.centre[2]
    return kinetic, potential


def mass_matrix(parts: list[Body]) -> ca.SX:
    """``M = d2K/dq'2`` (6x6), assembled as ``sum m J^T J + W^T I W`` over the bodies (:func:`bodies`).

    ``K`` is quadratic in ``q'``, so this is its Hessian exactly (tested), for less arithmetic
    than differentiating ``K`` twice.
    """
    mass = ca.SX.zeros(6, 6)
    for body in parts:
        translation, rotation = body.translation, body.rotation
        mass += body.mass * (translation.T @ translation) + rotation.T @ body.inertia_times(rotation)
    return 0.5 * (mass + mass.T)  # symmetric to the bit


def coriolis_terms(q: ca.SX, qd: ca.SX, parts: list[Body]) -> ca.SX:
    """``N`` of eq. 10 (6), as Kane's velocity terms over the bodies (:func:`bodies`).

    Eq. 10, ``N = (dM/dt) q' - dK/dq``, is the part of ``d/dt dK/dq' - dK/dq`` without ``q''``.
    For each rigid body that is ``m J^T (dJ/dt q') + W^T (I (dW/dt q') + w x I w)``: the
    centre's and the angular acceleration at ``q'' = 0`` (second directional derivatives along
    ``q'``), and the gyroscopic torque, in the frame of the inertia (the platform's body frame,
    {B} for the pods, whose axisymmetric inertia turns with their axis). The same numbers as
    differentiating ``K`` (tested to 1e-12), for far less arithmetic (docs/design.md).
    """
    velocity_terms = ca.SX.zeros(6)
    for body in parts:
        acceleration = ca.jtimes(ca.jtimes(body.centre, q, qd), q, qd)
        omega = body.angular_velocity
        angular_acceleration = ca.jtimes(omega, q, qd)
        torque = body.inertia_times(angular_acceleration) + ca.cross(omega, body.inertia_times(omega))
        velocity_terms += body.mass * (body.translation.T @ acceleration) + body.rotation.T @ torque
    return velocity_terms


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
    parts = bodies(q, qd, p, legs)
    kinetic, potential = energies(q, qd, p, parts)
    mass = mass_matrix(parts)
    coriolis = coriolis_terms(q, qd, parts)
    gravity = ca.gradient(potential, q)
    lengths = ca.vertcat(*[leg.length for leg in legs])
    jacobian = ca.jacobian(lengths, q)
    leg_rates = jacobian @ qd
    friction = friction_terms(q, qd, p, legs, leg_rates)
    twist = ca.vertcat(qd[0:3], platform_angular_velocity(q, qd))  # linear in q'
    return DynamicsExpressions(
        kinetic=kinetic,
        potential=potential,
        mass_matrix=mass,
        coriolis=coriolis,
        gravity=gravity,
        friction=friction,
        friction_power=-ca.dot(qd, friction),
        leg_lengths=lengths,
        leg_jacobian=jacobian,
        leg_rates=leg_rates,
        wrench_map=ca.jacobian(twist, qd),
    )
