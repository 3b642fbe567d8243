"""One leg's pods and joint friction in leg space: closed forms in the leg vector and its rate.

A leg's two pods move with its direction alone (the base joint is fixed), so their dynamics
are those of a system with the three coordinates ``l = P - B`` (the leg vector, m) and the
rates ``v = l' = P'`` (the platform joint's velocity, m/s). With ``L = |l|``, ``n = l / L``,
``Pi = 1 - n n^T``, ``L' = n . v`` and ``n' = Pi v / L``:

- The universal joint's angles ``th1 = atan2(-n . u2, n . n0)`` and ``th2 = asin(n . u1)`` have
  the rates ``th1' = g . v`` with ``g = (b n0 - a u2) / (L rho^2)`` (``a = n . n0``,
  ``b = n . u2``, ``rho^2 = a^2 + b^2 = cos^2 th2``) and ``th2' = Pi u1 . v / (L rho)``.
- The pods turn with ``w = n x v / L + s n``: the part across the leg that keeps ``n' = w x n``,
  and the spin ``s = w . n = th1' sin th2`` (``u2`` is across the leg), so ``w = W v`` with
  ``W = [n]x / L + n h^T``, ``h = sin th2 g``.
- The lower pod's centre is ``B + d_l n``, the upper's ``B + l - d_u n``; both have the inertia
  ``I = I_t Pi + I_a n n^T``. Hence the mass matrix
  ``M_l = m_u 1 + (m_l d_l^2 / L^2 - 2 m_u d_u / L + m_u d_u^2 / L^2) Pi + 2 (I_t Pi / L^2 + I_a h h^T)``
  and Kane's velocity terms from the accelerations at ``l'' = 0``:
  ``n'' = -(2 L' / L) n' - |n'|^2 n`` and ``w' = -(2 L' / L) n x v / L + s' n + s n'``.

These are the eqs. 9-10 of the twelve pods for a tenth of the arithmetic of differentiating
them in the pose coordinates; the tests compare the whole model with the derivatives of its
kinetic and potential energy, to 1e-12. :mod:`dynamics` maps the six legs onto the twist.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from stewart_fmu.model.friction import smooth_coulomb, spherical_friction_torque
from stewart_fmu.model.kinematics import ParameterView, UniversalJointFrame
from stewart_fmu.model.parameters import PlatformParameters


@dataclass(frozen=True)
class LegTerms:
    """A leg's terms at ``(l, v)``: each a CasADi SX expression (see the module).

    Attributes
    ----------
    mass : casadi.SX
        ``M_l`` (3x3, kg): the pods' kinetic energy is ``v^T M_l v / 2``.
    velocity_terms : casadi.SX
        ``N_l`` (3, N): Kane's velocity terms of the pods (their inertia force at ``l'' = 0``).
    gravity : casadi.SX
        ``dU/dl`` (3, N): the gradient of the pods' potential energy.
    friction : casadi.SX
        The friction of the prismatic, the universal and the spherical joint as a force on the
        platform joint (3, N), with the friction switch applied.
    platform_torque : casadi.SX
        The spherical joint's friction torque on the platform (3, N m), switch applied.

    """

    mass: ca.SX
    velocity_terms: ca.SX
    gravity: ca.SX
    friction: ca.SX
    platform_torque: ca.SX


def _leg_outputs(
    leg: ca.SX, v: ca.SX, omega_platform: ca.SX, u1: ca.SX, u2: ca.SX, n0: ca.SX, p: ParameterView
) -> list[ca.SX]:
    """``[M_l, N_l, dU/dl, friction force, platform torque]`` (see the module for the formulas)."""
    length = ca.norm_2(leg)
    n = leg / length
    rate = ca.dot(n, v)  # L'
    n_rate = (v - n * rate) / length  # n' = Pi v / L
    a, b, sin_th2 = ca.dot(n, n0), ca.dot(n, u2), ca.dot(n, u1)
    rho2 = a * a + b * b  # cos^2 th2

    def across(x: ca.SX) -> ca.SX:  # Pi x
        return x - n * ca.dot(n, x)

    c = b * n0 - a * u2  # across the leg already: n . c = b a - a b = 0
    g = c / (length * rho2)  # th1' = g . v
    k = across(u1) / (length * ca.sqrt(rho2))  # th2' = k . v
    th1_rate = ca.dot(g, v)
    h = sin_th2 * g
    spin = sin_th2 * th1_rate  # s = w . n
    # s' at l'' = 0: (n' . u1) th1' + sin th2 (g' . v), g' from c' = b' n0 - a' u2 and (L rho^2)'.
    a_rate, b_rate = ca.dot(n_rate, n0), ca.dot(n_rate, u2)
    scale_rate = rate / length + 2 * (a * a_rate + b * b_rate) / rho2
    th1_acceleration = (ca.dot(b_rate * n0 - a_rate * u2, v) - ca.dot(c, v) * scale_rate) / (length * rho2)
    n_cross_v = ca.cross(n, v)
    omega = n_cross_v / length + spin * n

    def w_transpose(x: ca.SX) -> ca.SX:  # W^T x
        return ca.cross(x, n) / length + h * ca.dot(n, x)

    def inertia(x: ca.SX) -> ca.SX:  # I x, the pod's inertia about its centre
        return p.I_pod_transverse * x + (p.I_pod_axial - p.I_pod_transverse) * n * ca.dot(n, x)

    # The mass matrix.
    lower_share, upper_share = p.d_lower_pod / length, p.d_upper_pod / length
    projector = ca.SX.eye(3) - n @ n.T
    translational = p.m_lower_pod * lower_share**2 - 2 * p.m_upper_pod * upper_share + p.m_upper_pod * upper_share**2
    rotational = 2 * p.I_pod_transverse / length**2
    mass = p.m_upper_pod * ca.SX.eye(3) + (translational + rotational) * projector + 2 * p.I_pod_axial * (h @ h.T)

    # Kane's velocity terms: the pods' centres' and angular accelerations at l'' = 0.
    n_acceleration = -(2 * rate / length) * n_rate - ca.dot(n_rate, n_rate) * n
    along = -(2 * rate / length) * n_rate  # Pi n''
    velocity_terms = p.m_lower_pod * p.d_lower_pod * lower_share * along
    velocity_terms += -p.m_upper_pod * p.d_upper_pod * (n_acceleration - upper_share * along)
    spin_rate = ca.dot(n_rate, u1) * th1_rate + sin_th2 * th1_acceleration
    angular_acceleration = -(2 * rate / length) * n_cross_v / length + spin_rate * n + spin * n_rate
    gyroscopic = (p.I_pod_axial - p.I_pod_transverse) * spin * ca.cross(omega, n)  # w x I w
    velocity_terms += 2 * w_transpose(inertia(angular_acceleration) + gyroscopic)

    # Gravity: U = g (m_l (B + d_l n)_z + m_u (B + l - d_u n)_z).
    e_z = ca.vertcat(0, 0, 1)
    gravity = p.gravity * (
        p.m_upper_pod * e_z + (p.m_lower_pod * p.d_lower_pod - p.m_upper_pod * p.d_upper_pod) * across(e_z) / length
    )

    # Friction: each joint's against its own rate r, as (dr/dv)^T f(r); power -r . f(r) <= 0.
    prismatic = p.c_prismatic * rate + smooth_coulomb(rate, p.f_coulomb_prismatic, p.v_smooth)
    force = n * prismatic + g * smooth_coulomb(th1_rate, p.tau_coulomb_universal, p.v_smooth)
    force += k * smooth_coulomb(ca.dot(k, v), p.tau_coulomb_universal, p.v_smooth)
    spherical = spherical_friction_torque(omega_platform - omega, p.tau_coulomb_spherical, p.v_smooth)
    force -= w_transpose(spherical)
    return [mass, velocity_terms, gravity, p.friction * force, p.friction * spherical]


@functools.lru_cache(maxsize=1)
def leg_function() -> ca.Function:
    """``(l, v, w, u1, u2_home, n0, p) -> (M_l, N_l, dU/dl, friction force, platform torque)``.

    ``w`` is the platform's angular velocity (rad/s), ``(u1, u2_home, n0)`` the leg's universal
    joint frame, ``p`` the parameter vector. An SX function: called with SX arguments, it
    inlines into the caller's expression.
    """
    leg, v, w = (ca.SX.sym(name, 3) for name in ("l", "v", "w"))
    u1, u2, n0 = (ca.SX.sym(name, 3) for name in ("u1", "u2_home", "n0"))
    pvec = ca.SX.sym("p", len(PlatformParameters.names()))
    return ca.Function(
        "leg_terms",
        [leg, v, w, u1, u2, n0, pvec],
        _leg_outputs(leg, v, w, u1, u2, n0, ParameterView(pvec)),
        ["l", "v", "w", "u1", "u2_home", "n0", "p"],
        ["M", "N", "G", "friction", "torque"],
    )


def leg_terms(leg: ca.SX, v: ca.SX, omega_platform: ca.SX, frame: UniversalJointFrame, pvec: ca.SX) -> LegTerms:
    """:class:`LegTerms` of one leg at leg vector ``l`` and rate ``v``, inlined (see :func:`leg_function`)."""
    return LegTerms(*leg_function()(leg, v, omega_platform, frame.u1, frame.u2_home, frame.n0, pvec))
