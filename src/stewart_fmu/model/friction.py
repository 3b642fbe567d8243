"""The friction laws of the Stewart platform's joints (docs/contract.md section 3).

Each joint's friction acts against that joint's own rate ``r`` (linear in ``q'``) and is
mapped through the rate's Jacobian, ``Q_f += (dr/dq')^T f(r)`` (``leg_space.py`` does that per
leg). Because every ``f`` points along ``r``, the friction power ``-q'^T Q_f = -sum r . f(r)``
can never be positive.
"""

from __future__ import annotations

import casadi as ca

_NORM_FLOOR = 1e-12
"""Added under the square root of ``|w_rel|`` so that its derivative exists at 0 (rad/s)^2."""


def smooth_coulomb(rate: ca.SX, level: ca.SX, v_smooth: ca.SX) -> ca.SX:
    """Coulomb friction ``level tanh(rate / v_smooth)``, a smooth ``level sign(rate)``."""
    return level * ca.tanh(rate / v_smooth)


def spherical_friction_torque(w_rel: ca.SX, level: ca.SX, v_smooth: ca.SX) -> ca.SX:
    """Vector Coulomb torque ``level tanh(|w| / v_s) w / |w|``, smooth at ``w = 0``."""
    speed = ca.sqrt(ca.dot(w_rel, w_rel) + _NORM_FLOOR)
    return level * ca.tanh(speed / v_smooth) / speed * w_rel
