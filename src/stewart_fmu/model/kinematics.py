"""Kinematics of the 6-UPS Stewart platform as CasADi expressions (docs/contract.md sections 1 and 3).

Everything here builds symbolic expressions from a pose ``q = [x, y, z, roll, pitch, yaw]``
(m, rad), its rates ``q'`` and a parameter vector; :mod:`stewart_fmu.model.model` turns them
into CasADi functions once.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from stewart_fmu.model.parameters import HOME_HEIGHT_M, PlatformParameters

N_LEGS = 6


class ParameterView:
    """Read the entries of a symbolic parameter vector by their :class:`PlatformParameters` names.

    Parameters
    ----------
    vector : casadi.SX
        Column of length ``len(PlatformParameters.names())``.

    """

    def __init__(self, vector: ca.SX) -> None:
        self._vector = vector
        self._index = {name: i for i, name in enumerate(PlatformParameters.names())}

    def __getattr__(self, name: str) -> ca.SX:
        index = self.__dict__["_index"]
        if name not in index:
            raise AttributeError(name)
        return self.__dict__["_vector"][index[name]]


def rotation_matrix(roll: ca.SX, pitch: ca.SX, yaw: ca.SX) -> ca.SX:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)``, the orientation of {P} in {B} (the paper's eq. 2)."""
    cr, sr = ca.cos(roll), ca.sin(roll)
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def platform_angular_velocity(q: ca.SX, qd: ca.SX) -> ca.SX:
    """Angular velocity of the platform in {B} (rad/s) from the Euler-angle rates.

    For ``R = Rz Ry Rx``: ``w = yaw' e_z + pitch' Rz e_y + roll' Rz Ry e_x``.
    """
    pitch, yaw = q[4], q[5]
    droll, dpitch, dyaw = qd[3], qd[4], qd[5]
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        -sy * dpitch + cy * cp * droll,
        cy * dpitch + sy * cp * droll,
        dyaw - sp * droll,
    )


def euler_angle_rates(q: ca.SX, omega: ca.SX) -> ca.SX:
    """The Euler-angle rates ``[roll', pitch', yaw']`` that give the angular velocity ``omega`` in {B}.

    The inverse of :func:`platform_angular_velocity` (defined while ``cos(pitch) != 0``).
    """
    pitch, yaw = q[4], q[5]
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    roll_rate = (cy * omega[0] + sy * omega[1]) / ca.cos(pitch)
    return ca.vertcat(roll_rate, cy * omega[1] - sy * omega[0], omega[2] + ca.sin(pitch) * roll_rate)


def _circle_points(radius: ca.SX, angles_deg: list[ca.SX]) -> ca.SX:
    return ca.horzcat(*[radius * ca.vertcat(ca.cos(a * ca.pi / 180), ca.sin(a * ca.pi / 180), 0) for a in angles_deg])


def base_joints(p: ParameterView) -> ca.SX:
    """Base (universal) joint centres ``B_i`` in {B}, as the columns of a 3x6 matrix (m)."""
    return _circle_points(p.r_base, [getattr(p, f"base_angle_{i}") for i in range(1, 7)])


def platform_joints_local(p: ParameterView) -> ca.SX:
    """Platform (spherical) joint centres ``P_i`` in {P}, as the columns of a 3x6 matrix (m)."""
    return _circle_points(p.r_platform, [getattr(p, f"platform_angle_{i}") for i in range(1, 7)])


def platform_joints(q: ca.SX, p: ParameterView) -> ca.SX:
    """Platform joint centres in {B} at pose ``q``, as the columns of a 3x6 matrix (m)."""
    rotation = rotation_matrix(q[3], q[4], q[5])
    return ca.repmat(q[0:3], 1, N_LEGS) + rotation @ platform_joints_local(p)


def _normalize(v: ca.SX) -> ca.SX:
    return v / ca.norm_2(v)


@dataclass(frozen=True)
class UniversalJointFrame:
    """The fixed frame of one universal joint: ``u1`` in the base, ``u2`` and ``n0`` at home.

    ``(u1, u2, n0)`` is right-handed: ``u1 = normalize(e_z x n0)``, ``u2 = n0 x u1``.
    """

    u1: ca.SX
    u2_home: ca.SX
    n0: ca.SX


def universal_joint_frames(p: ParameterView) -> list[UniversalJointFrame]:
    """The six universal joint frames, from each leg's direction at the home pose."""
    home = ca.vertcat(0, 0, HOME_HEIGHT_M, 0, 0, 0)
    legs_home = platform_joints(home, p) - base_joints(p)
    frames = []
    for i in range(N_LEGS):
        n0 = _normalize(legs_home[:, i])
        u1 = _normalize(ca.vertcat(-n0[1], n0[0], 0))  # e_z x n0
        frames.append(UniversalJointFrame(u1=u1, u2_home=ca.cross(n0, u1), n0=n0))
    return frames


@dataclass(frozen=True)
class LegKinematics:
    """Symbolic kinematics of one leg at pose ``q`` with rates ``q'``.

    Attributes
    ----------
    length : casadi.SX
        Leg length ``L_i`` (m).
    direction : casadi.SX
        Unit vector ``n_i`` from the base joint to the platform joint.
    base_joint, platform_joint : casadi.SX
        Joint centres in {B} (m).
    theta1, theta2 : casadi.SX
        Universal joint angles (rad): ``n = Rot(u1, th1) Rot(u2, th2) n0``.
    dtheta1, dtheta2 : casadi.SX
        Their rates (rad/s).
    pod_angular_velocity : casadi.SX
        ``w_i = th1' u1 + th2' u2(th1)`` in {B} (rad/s), shared by both pods; its component
        along the leg, ``th1' (u1 . n)``, is the pod spin that simplified models drop.

    """

    length: ca.SX
    direction: ca.SX
    base_joint: ca.SX
    platform_joint: ca.SX
    theta1: ca.SX
    theta2: ca.SX
    dtheta1: ca.SX
    dtheta2: ca.SX
    pod_angular_velocity: ca.SX


def leg_kinematics(q: ca.SX, qd: ca.SX, p: ParameterView) -> list[LegKinematics]:
    """Kinematics of the six legs: lengths, directions, universal joint angles and rates."""
    base = base_joints(p)
    top = platform_joints(q, p)
    legs = []
    for i, frame in enumerate(universal_joint_frames(p)):
        vector = top[:, i] - base[:, i]
        length = ca.norm_2(vector)
        n = vector / length
        # n in the joint frame is (sin th2, -cos th2 sin th1, cos th2 cos th1).
        theta2 = ca.asin(ca.dot(n, frame.u1))
        theta1 = ca.atan2(-ca.dot(n, frame.u2_home), ca.dot(n, frame.n0))
        dtheta1 = ca.jtimes(theta1, q, qd)
        dtheta2 = ca.jtimes(theta2, q, qd)
        u2 = ca.cos(theta1) * frame.u2_home + ca.sin(theta1) * frame.n0
        omega = dtheta1 * frame.u1 + dtheta2 * u2
        legs.append(
            LegKinematics(
                length=length,
                direction=n,
                base_joint=base[:, i],
                platform_joint=top[:, i],
                theta1=theta1,
                theta2=theta2,
                dtheta1=dtheta1,
                dtheta2=dtheta2,
                pod_angular_velocity=omega,
            )
        )
    return legs


def leg_lengths(q: ca.SX, p: ParameterView) -> ca.SX:
    """The six leg lengths at pose ``q`` (m): inverse kinematics."""
    legs = platform_joints(q, p) - base_joints(p)
    return ca.vertcat(*[ca.norm_2(legs[:, i]) for i in range(N_LEGS)])
