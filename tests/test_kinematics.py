"""Kinematics: home geometry, inverse/forward kinematics, Jacobian, universal joint angles."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from stewart_fmu.errors import KinematicsError, ParameterError, StrokeError
from stewart_fmu.model.kinematics import ParameterView, leg_kinematics, rotation_matrix
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel


def random_poses(n: int, seed: int = 1) -> np.ndarray:
    """Reachable poses across the workspace (and beyond the trajectories'): +-10 cm, +-0.2 rad."""
    rng = np.random.default_rng(seed)
    model = StewartPlatformModel()
    low = np.array([-0.10, -0.10, 0.42, -0.2, -0.2, -0.2])
    high = np.array([0.10, 0.10, 0.60, 0.2, 0.2, 0.2])
    poses = []
    while len(poses) < n:
        pose = rng.uniform(low, high)
        lengths = model.leg_lengths(pose, check_stroke=False)
        if np.all((lengths > 0.40) & (lengths < 0.75)):
            poses.append(pose)
    return np.array(poses)


def test_home_leg_length_is_spec_value(model: StewartPlatformModel) -> None:
    assert np.allclose(model.leg_lengths(HOME_POSE), 0.5630163, atol=5e-8)


def test_rotation_matrix_is_rz_ry_rx_and_orthonormal() -> None:
    roll, pitch, yaw = 0.3, -0.2, 0.7
    rotation = np.array(ca.DM(rotation_matrix(roll, pitch, yaw)))

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    assert np.allclose(rotation, rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-15)
    assert np.allclose(rotation[2], [-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)])
    assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-15)


def test_forward_kinematics_inverts_inverse_kinematics(model: StewartPlatformModel) -> None:
    worst = 0.0
    for pose in random_poses(200):
        lengths = model.leg_lengths(pose)
        recovered = model.forward_kinematics(lengths, q_guess=HOME_POSE)
        worst = max(worst, float(np.max(np.abs(recovered - pose))))
    assert worst < 1e-10


def test_leg_jacobian_matches_finite_differences(model: StewartPlatformModel) -> None:
    eps = 1e-6
    for pose in random_poses(20, seed=2):
        jacobian = model.leg_jacobian(pose)
        numeric = np.column_stack(
            [
                (model.leg_lengths(pose + eps * e, False) - model.leg_lengths(pose - eps * e, False)) / (2 * eps)
                for e in np.eye(6)
            ]
        )
        assert np.allclose(jacobian, numeric, atol=1e-8)


def test_forward_kinematics_rejects_lengths_outside_stroke(model: StewartPlatformModel) -> None:
    with pytest.raises(StrokeError, match=r"leg 4 \(L4\) length 0.8 m is outside the stroke \[0.4, 0.75\] m"):
        model.forward_kinematics([0.56, 0.56, 0.56, 0.8, 0.56, 0.56])


def test_forward_kinematics_reports_non_convergence(model: StewartPlatformModel) -> None:
    lengths = model.leg_lengths([0.05, -0.04, 0.52, 0.1, -0.1, 0.12])
    with pytest.raises(KinematicsError, match="did not converge"):
        model.forward_kinematics(lengths, max_iter=2)


def test_unreachable_pose_names_the_leg(model: StewartPlatformModel) -> None:
    with pytest.raises(StrokeError, match=r"leg \d \(L\d\) length .* outside the stroke"):
        model.leg_lengths([0.0, 0.0, 0.9, 0.0, 0.0, 0.0])


def test_nan_pose_is_rejected_by_name(model: StewartPlatformModel) -> None:
    with pytest.raises(ParameterError, match="roll = nan is not finite"):
        model.leg_lengths([0.0, 0.0, 0.5, np.nan, 0.0, 0.0])


def _leg_function() -> ca.Function:
    q, qd = ca.SX.sym("q", 6), ca.SX.sym("qd", 6)
    p = ca.SX.sym("p", len(PlatformParameters.names()))
    outputs = []
    for leg in leg_kinematics(q, qd, ParameterView(p)):
        spin_axis = ca.dot(leg.pod_angular_velocity, leg.direction)
        outputs += [
            leg.direction,
            ca.jtimes(leg.direction, q, qd),
            leg.pod_angular_velocity,
            spin_axis,
            leg.dtheta1,
            leg.theta1,
            leg.theta2,
        ]
    return ca.Function("legs", [q, qd, p], outputs)


def test_pod_angular_velocity_is_leg_swing_plus_universal_joint_spin() -> None:
    """w = th1' u1 + th2' u2: its part across the leg is n x n', its part along it th1' (u1 . n)."""
    legs = _leg_function()
    params = PlatformParameters()
    p = params.to_vector()
    rng = np.random.default_rng(3)
    from stewart_fmu.model.kinematics import universal_joint_frames

    frames = [np.array(ca.DM(f.u1)).ravel() for f in universal_joint_frames(ParameterView(ca.DM(p)))]
    for pose in random_poses(10, seed=4):
        rates = rng.normal(size=6) * 0.3
        values = [np.array(v).ravel() for v in legs(pose, rates, p)]
        for i in range(6):
            n, ndot, omega, spin, dth1 = values[7 * i : 7 * i + 5]
            across = omega - spin * n
            assert np.allclose(across, np.cross(n, ndot), atol=1e-12)
            assert spin == pytest.approx(dth1[0] * np.dot(frames[i], n), abs=1e-12)


def test_universal_joint_angles_are_zero_at_home() -> None:
    values = [np.array(v).ravel() for v in _leg_function()(HOME_POSE, np.zeros(6), PlatformParameters().to_vector())]
    for i in range(6):
        assert abs(values[7 * i + 5][0]) < 1e-14 and abs(values[7 * i + 6][0]) < 1e-14
