"""Joint friction of the Stewart platform as a generalised force (SPEC.md section 3).

Each joint's friction acts against that joint's own rate ``r`` (which is linear in ``q'``) and
is mapped to the pose coordinates through the rate's Jacobian: ``Q_f += (dr/dq')^T f(r)``.
Because every ``f`` points along ``r``, the friction power ``-q'^T Q_f = -sum r . f(r)`` can
never be positive.
"""

from __future__ import annotations

import casadi as ca

from stewart_fmu.model.kinematics import LegKinematics, ParameterView, platform_angular_velocity

_NORM_FLOOR = 1e-12
"""Added under the square root of ``|w_rel|`` so that its derivative exists at 0 (rad/s)^2."""


def smooth_coulomb(rate: ca.SX, level: ca.SX, v_smooth: ca.SX) -> ca.SX:
    """Coulomb friction ``level tanh(rate / v_smooth)``, a smooth ``level sign(rate)``."""
    return level * ca.tanh(rate / v_smooth)


def spherical_friction_torque(w_rel: ca.SX, level: ca.SX, v_smooth: ca.SX) -> ca.SX:
    """Vector Coulomb torque ``level tanh(|w| / v_s) w / |w|``, smooth at ``w = 0``."""
    speed = ca.sqrt(ca.dot(w_rel, w_rel) + _NORM_FLOOR)
    return level * ca.tanh(speed / v_smooth) / speed * w_rel


def friction_terms(q: ca.SX, qd: ca.SX, p: ParameterView, legs: list[LegKinematics], leg_rates: ca.SX) -> ca.SX:
    """Generalised friction force ``Q_f(q, q')`` of all 18 joints, zero when ``friction`` is off.

    Parameters
    ----------
    q, qd : casadi.SX
        Pose (m, rad) and pose rates (m/s, rad/s).
    p : ParameterView
        Symbolic parameters.
    legs : list of LegKinematics
        The six legs' kinematics at ``(q, q')``.
    leg_rates : casadi.SX
        ``L' = J q'`` (m/s).

    """
    omega_platform = platform_angular_velocity(q, qd)
    total = ca.SX.zeros(6, 1)
    for i, leg in enumerate(legs):
        prismatic = p.c_prismatic * leg_rates[i] + smooth_coulomb(leg_rates[i], p.f_coulomb_prismatic, p.v_smooth)
        total += ca.jacobian(leg_rates[i], qd).T * prismatic
        for rate in (leg.dtheta1, leg.dtheta2):
            total += ca.jacobian(rate, qd).T * smooth_coulomb(rate, p.tau_coulomb_universal, p.v_smooth)
        w_rel = omega_platform - leg.pod_angular_velocity
        torque = spherical_friction_torque(w_rel, p.tau_coulomb_spherical, p.v_smooth)
        total += ca.jacobian(w_rel, qd).T @ torque
    return p.friction * total
