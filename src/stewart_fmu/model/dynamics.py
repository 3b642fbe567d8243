"""The improved Lagrangian dynamics of the Stewart platform (the paper's eqs. 6-11, docs/contract.md section 3).

``M(q) q'' + N(q, q') + G(q) + Q_f(q, q') = J(q)^T F + E(q)^T w``

``w = [f; m]`` is an external wrench on the platform (N, N m), in {B}, at the platform centre;
``E`` maps the pose rates to the centre's velocity and the platform's angular velocity in {B}
(``[v; omega] = E q'``), so ``E^T w`` is the wrench's generalised force by virtual work.

The kinetic energy ``K`` of the platform and of all twelve pods, pod spin included, and the
potential energy ``U`` are CasADi expressions in ``(q, q')``. ``M = d2K/dq'2`` (eq. 9), ``N``
(eq. 10), ``G = dU/dq`` (eq. 11) and the friction are the same numbers evaluated for far less
arithmetic (tests compare them with eqs. 9-11 by automatic differentiation of ``K`` and ``U``,
to 1e-12):

- For rigid bodies Lagrange's equations are Kane's, in any generalised speeds. Here they are
  the platform's twist ``nu = [c'; w] = E q'`` (its centre's velocity and angular velocity,
  in {B}), so every term is ``E^T`` times its twist-space part: ``M = E^T M_nu E`` and
  ``N = E^T (M_nu E' q' + n_nu)``.
- A leg's pods and joint friction depend on the leg vector ``l = P - B`` and its rate
  ``P' = c' + w x r`` alone (``r`` the joint's offset from the centre), so they are worked out
  in those three coordinates (:mod:`leg_space`) and carried to the twist by
  ``P' = G nu``, ``G = [1, -[r]x]``: each contributes ``G^T (M_l P'' + N_l)`` with
  ``P'' = G nu' + w x (w x r)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from stewart_fmu.model.kinematics import (
    ParameterView,
    UniversalJointFrame,
    base_joints,
    leg_kinematics,
    platform_angular_velocity,
    platform_joints_local,
    rotation_matrix,
    universal_joint_frames,
)
from stewart_fmu.model.leg_space import leg_terms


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
    twist_mass : casadi.SX
        ``M_nu`` (6x6), the mass matrix in the twist ``nu = E q'``: ``M = E^T M_nu E``.
    twist_bias : casadi.SX
        ``n_nu + g_nu + f_nu`` (6): the velocity terms, gravity and friction in the twist, so
        that ``M_nu nu' + twist_bias = leg_force_map F + w`` with ``nu' = E q'' + E' q'``.
    twist_rate : casadi.SX
        ``E' q'`` (6): the twist's rate at ``q'' = 0``.
    leg_force_map : casadi.SX
        ``A`` (6x6): column ``i`` is the wrench of a unit force along leg ``i``, ``[n; r x n]``;
        ``J = A^T E``.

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
    twist_mass: ca.SX
    twist_bias: ca.SX
    twist_rate: ca.SX
    leg_force_map: ca.SX


def kinetic_and_potential_energy(q: ca.SX, qd: ca.SX, p: ParameterView) -> tuple[ca.SX, ca.SX]:
    """``(K, U)`` (J): the platform (in its body frame) and the twelve pods (in {B}, pod spin included).

    Straight from the bodies' velocities in the pose coordinates: what the tests differentiate
    to check the equations of motion, and what the energy balance reads.
    """
    rotation = rotation_matrix(q[3], q[4], q[5])
    principal = ca.vertcat(p.I_platform_xx, p.I_platform_yy, p.I_platform_zz)
    omega_body = rotation.T @ platform_angular_velocity(q, qd)
    kinetic = 0.5 * p.m_platform * ca.dot(qd[0:3], qd[0:3]) + 0.5 * ca.dot(omega_body, principal * omega_body)
    potential = p.m_platform * p.gravity * q[2]
    for leg in leg_kinematics(q, qd, p):
        n = leg.direction

        def pod_inertia_times(w: ca.SX, n: ca.SX = n) -> ca.SX:
            return p.I_pod_transverse * w + (p.I_pod_axial - p.I_pod_transverse) * n @ (n.T @ w)

        omega = leg.pod_angular_velocity
        for mass, centre in (
            (p.m_lower_pod, leg.base_joint + p.d_lower_pod * n),
            (p.m_upper_pod, leg.platform_joint - p.d_upper_pod * n),
        ):
            velocity = ca.jtimes(centre, q, qd)
            kinetic += 0.5 * mass * ca.dot(velocity, velocity) + 0.5 * ca.dot(omega, pod_inertia_times(omega))
            potential += mass * p.gravity * centre[2]
    return kinetic, potential


def _leg_twist_mass(mass: ca.SX, r: ca.SX) -> ca.SX:
    """``G^T M_l G`` for ``G = [1, -[r]x]``, by blocks: ``[[M_l, C^T], [C, [r]x C^T]]``, ``C = [r]x M_l``."""
    across = ca.horzcat(*[ca.cross(r, mass[:, j]) for j in range(3)])  # C
    corner = ca.horzcat(*[ca.cross(r, across[j, :].T) for j in range(3)])  # [r]x C^T
    return ca.vertcat(ca.horzcat(mass, across.T), ca.horzcat(across, corner))


def _twist_force(force: ca.SX, r: ca.SX) -> ca.SX:
    """``G^T f = [f; r x f]``: a force at the joint as a wrench at the centre."""
    return ca.vertcat(force, ca.cross(r, force))


GEOMETRY_SIZE = 5 * 18
"""Length of :func:`geometry_vector`: the joints and the universal joint frames, 3x6 each."""


def geometry_vector(pvec: ca.SX) -> ca.SX:
    """What depends on the parameters alone: base joints, platform joints in {P}, universal joint frames.

    Columns of 3x6 stacked: ``B_i`` (m), ``P_i`` in {P} (m), then ``u1``, ``u2_home`` and ``n0``.
    Computed once per step instead of once per evaluation of the dynamics (a tenth of them).
    """
    p = ParameterView(pvec)
    frames = universal_joint_frames(p)
    columns = [base_joints(p), platform_joints_local(p)]
    columns += [ca.horzcat(*[getattr(f, name) for f in frames]) for name in ("u1", "u2_home", "n0")]
    return ca.vertcat(*[ca.vec(c) for c in columns])


def model_vector(pvec: ca.SX | ca.DM) -> ca.SX | ca.DM:
    """``[p; geometry_vector(p)]``: the parameters with what depends on them alone (symbols or numbers).

    For functions evaluated many times with the same parameters (the NMPC's): given this vector,
    they compute no geometry.
    """
    return ca.vertcat(pvec, geometry_vector(pvec))


def _unpack_geometry(geometry: ca.SX) -> tuple[ca.SX, ca.SX, list[UniversalJointFrame]]:
    base, local, u1, u2, n0 = (ca.reshape(geometry[18 * k : 18 * (k + 1)], 3, 6) for k in range(5))
    return base, local, [UniversalJointFrame(u1[:, i], u2[:, i], n0[:, i]) for i in range(6)]


def dynamics_expressions(q: ca.SX, qd: ca.SX, pvec: ca.SX, geometry: ca.SX | None = None) -> DynamicsExpressions:
    """All terms of the equations of motion (see the module: twist space, legs in leg space).

    Parameters
    ----------
    q, qd : casadi.SX
        Pose ``[x, y, z, roll, pitch, yaw]`` (m, rad) and its rates (m/s, rad/s), 6x1 each.
    pvec : casadi.SX
        Parameter vector in the order of :meth:`PlatformParameters.names`.
    geometry : casadi.SX, optional
        :func:`geometry_vector` of ``pvec`` (a symbol, for a caller that computes it once);
        computed from ``pvec`` when omitted.

    """
    p = ParameterView(pvec)
    base, local, frames = _unpack_geometry(geometry_vector(pvec) if geometry is None else geometry)
    centre_velocity, omega = qd[0:3], platform_angular_velocity(q, qd)
    twist = ca.vertcat(centre_velocity, omega)  # linear in q'
    twist_map = ca.jacobian(twist, qd)  # E
    twist_rate = ca.jtimes(twist, q, qd)  # E' q'
    rotation = rotation_matrix(q[3], q[4], q[5])
    inertia = rotation @ ca.diag(ca.vertcat(p.I_platform_xx, p.I_platform_yy, p.I_platform_zz)) @ rotation.T
    mass = ca.diagcat(p.m_platform * ca.SX.eye(3), inertia)  # M_nu, completed by the legs
    velocity_terms = ca.vertcat(ca.SX.zeros(3), ca.cross(omega, inertia @ omega))  # n_nu
    gravity = ca.vertcat(0, 0, p.m_platform * p.gravity, 0, 0, 0)
    friction = ca.SX.zeros(6)
    leg_wrenches, lengths = [], []
    offsets = rotation @ local
    for i, frame in enumerate(frames):
        r = offsets[:, i]
        vector = q[0:3] + r - base[:, i]
        leg = leg_terms(vector, centre_velocity + ca.cross(omega, r), omega, frame, pvec)
        mass += _leg_twist_mass(leg.mass, r)
        velocity_terms += _twist_force(leg.mass @ ca.cross(omega, ca.cross(omega, r)) + leg.velocity_terms, r)
        gravity += _twist_force(leg.gravity, r)
        friction += _twist_force(leg.friction, r) + ca.vertcat(ca.SX.zeros(3), leg.platform_torque)
        length = ca.norm_2(vector)
        lengths.append(length)
        leg_wrenches.append(_twist_force(vector / length, r))
    leg_force_map = ca.horzcat(*leg_wrenches)
    jacobian = leg_force_map.T @ twist_map  # dL/dq
    kinetic, potential = kinetic_and_potential_energy(q, qd, p)
    generalised_friction = twist_map.T @ friction
    return DynamicsExpressions(
        kinetic=kinetic,
        potential=potential,
        mass_matrix=_symmetric(twist_map.T @ mass @ twist_map),
        coriolis=twist_map.T @ (mass @ twist_rate + velocity_terms),
        gravity=twist_map.T @ gravity,
        friction=generalised_friction,
        friction_power=-ca.dot(qd, generalised_friction),
        leg_lengths=ca.vertcat(*lengths),
        leg_jacobian=jacobian,
        leg_rates=jacobian @ qd,
        wrench_map=twist_map,
        twist_mass=_symmetric(mass),
        twist_bias=velocity_terms + gravity + friction,
        twist_rate=twist_rate,
        leg_force_map=leg_force_map,
    )


def _symmetric(matrix: ca.SX) -> ca.SX:
    return 0.5 * (matrix + matrix.T)  # symmetric to the bit
