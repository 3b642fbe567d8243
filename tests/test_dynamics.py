"""Dynamics: mass matrix, inverse/forward dynamics, energy and power balance, friction, pod spin."""

from __future__ import annotations

import numpy as np
import pytest
from test_kinematics import _leg_function, random_poses

from stewart_fmu.model.kinematics import rotation_matrix
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel


def random_states(n: int, seed: int, speed: float = 0.5) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(pose, rng.normal(size=6) * speed) for pose in random_poses(n, seed)]


@pytest.mark.parametrize("axial", [0.0, 0.0125])
def test_mass_matrix_symmetric_positive_definite(functions: StewartModel, axial: float) -> None:
    model = StewartPlatformModel(PlatformParameters(I_pod_axial=axial), functions)
    for pose in random_poses(50, seed=5):
        mass = model.mass_matrix(pose)
        assert np.array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass).min() > 0.05


def test_mass_matrix_is_the_hessian_of_the_kinetic_energy() -> None:
    # M is assembled from the bodies' velocity Jacobians; eq. 9 defines it as d2K/dq'2.
    import casadi as ca

    from stewart_fmu.model.dynamics import dynamics_expressions

    q, qd, p = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("p", StewartModel.n_params)
    terms = dynamics_expressions(q, qd, p)
    both = ca.Function("both", [q, qd, p], [terms.mass_matrix, ca.hessian(terms.kinetic, qd)[0]])
    params = PlatformParameters(I_pod_axial=0.0125).to_vector()
    for pose, rates in random_states(20, seed=11):
        assembled, hessian = (np.asarray(m) for m in both(pose, rates, params))
        assert np.abs(assembled - hessian).max() < 1e-12 * np.abs(hessian).max()


def test_coriolis_term_is_eq_10_by_differentiating_the_kinetic_energy() -> None:
    # N is evaluated body by body (Kane's velocity terms); eq. 10 defines it from K:
    # N = (dM/dt) q' - dK/dq, with (dM/dt) q' the derivative of the momentum dK/dq' along q'.
    import casadi as ca

    from stewart_fmu.model.dynamics import dynamics_expressions

    q, qd, p = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("p", StewartModel.n_params)
    terms = dynamics_expressions(q, qd, p)
    eq_10 = ca.jtimes(ca.gradient(terms.kinetic, qd), q, qd) - ca.gradient(terms.kinetic, q)
    both = ca.Function("both", [q, qd, p], [terms.coriolis, eq_10])
    for params in (PlatformParameters(I_pod_axial=0.0125), PlatformParameters(m_platform=3.0, I_pod_transverse=0.02)):
        for pose, rates in random_states(20, seed=12):
            kane, lagrange = (np.asarray(n).ravel() for n in both(pose, rates * 5.0, params.to_vector()))
            assert np.abs(kane - lagrange).max() < 1e-12 * np.abs(lagrange).max()
            assert np.abs(lagrange).max() > 1e-3  # a state that moves: the term is not zero


def test_gravity_is_the_gradient_of_the_potential_energy() -> None:
    # G is assembled leg by leg in the twist; eq. 11 defines it as dU/dq.
    import casadi as ca

    from stewart_fmu.model.dynamics import dynamics_expressions

    q, qd, p = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("p", StewartModel.n_params)
    terms = dynamics_expressions(q, qd, p)
    both = ca.Function("both", [q, qd, p], [terms.gravity, ca.gradient(terms.potential, q)])
    params = PlatformParameters(m_lower_pod=0.3, d_lower_pod=0.12).to_vector()
    for pose, rates in random_states(20, seed=13):
        assembled, gradient = (np.asarray(g).ravel() for g in both(pose, rates, params))
        assert np.abs(assembled - gradient).max() < 1e-12 * np.abs(gradient).max()


def test_friction_is_each_joints_friction_through_its_rate_jacobian() -> None:
    # Q_f = sum (dr/dq')^T f(r) over the 18 joints (docs/contract.md section 3), each rate r from the
    # pose-coordinate kinematics here; the model works it out per leg in leg space.
    import casadi as ca

    from stewart_fmu.model.dynamics import dynamics_expressions
    from stewart_fmu.model.friction import smooth_coulomb, spherical_friction_torque
    from stewart_fmu.model.kinematics import ParameterView, leg_kinematics, platform_angular_velocity

    q, qd, pvec = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("p", StewartModel.n_params)
    p = ParameterView(pvec)
    expected = ca.SX.zeros(6)
    for leg in leg_kinematics(q, qd, p):
        rate = ca.jtimes(leg.length, q, qd)
        force = p.c_prismatic * rate + smooth_coulomb(rate, p.f_coulomb_prismatic, p.v_smooth)
        expected += ca.gradient(rate, qd) * force
        for angle_rate in (leg.dtheta1, leg.dtheta2):
            expected += ca.gradient(angle_rate, qd) * smooth_coulomb(angle_rate, p.tau_coulomb_universal, p.v_smooth)
        relative = platform_angular_velocity(q, qd) - leg.pod_angular_velocity
        torque = spherical_friction_torque(relative, p.tau_coulomb_spherical, p.v_smooth)
        expected += ca.jacobian(relative, qd).T @ torque
    terms = dynamics_expressions(q, qd, pvec)
    both = ca.Function("both", [q, qd, pvec], [terms.friction, p.friction * expected])
    params = PlatformParameters(f_coulomb_prismatic=2.0, tau_coulomb_spherical=0.3).to_vector()
    for pose, rates in random_states(20, seed=14, speed=0.05):  # slow: inside the Coulomb smoothing too
        assembled, joints = (np.asarray(f).ravel() for f in both(pose, rates, params))
        assert np.abs(assembled - joints).max() < 1e-12 * np.abs(joints).max()
        assert np.abs(joints).max() > 1e-3


@pytest.mark.parametrize("loaded", [False, True])
def test_inverse_then_forward_dynamics_returns_the_acceleration(model: StewartPlatformModel, loaded: bool) -> None:
    rng = np.random.default_rng(6)
    worst = 0.0
    for pose, rates in random_states(50, seed=6):
        qdd = rng.normal(size=6) * 2.0
        wrench = rng.normal(size=6) * (5.0 if loaded else 0.0)
        forces = model.inverse_dynamics(pose, rates, qdd, wrench)
        worst = max(worst, float(np.max(np.abs(model.forward_dynamics(pose, rates, forces, wrench) - qdd))))
    assert worst < 1e-9


def test_a_wrench_the_legs_carry_changes_the_forces_by_its_static_share(model: StewartPlatformModel) -> None:
    """A 5 N push up at home takes 5 N off the legs' total vertical support, shared by symmetry."""
    unloaded = model.static_forces(HOME_POSE)
    loaded = model.inverse_dynamics(HOME_POSE, np.zeros(6), np.zeros(6), [0, 0, 5.0, 0, 0, 0])
    change = unloaded - loaded
    assert np.allclose(change, change[0], rtol=1e-9)
    vertical_cosine = model.leg_jacobian(HOME_POSE)[:, 2]  # dL/dz
    assert change @ vertical_cosine == pytest.approx(5.0, rel=1e-9)


def test_static_forces_hold_the_platform(model: StewartPlatformModel) -> None:
    for pose in random_poses(10, seed=7):
        forces = model.static_forces(pose)
        assert np.max(np.abs(model.forward_dynamics(pose, np.zeros(6), forces))) < 1e-10
    assert np.allclose(model.static_forces(HOME_POSE), model.static_forces(HOME_POSE)[0])  # symmetric at home


def _angular_velocity(pose: np.ndarray, rates: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """The platform's angular velocity in {B} from R' R^T by central differences (independent of the model's map)."""

    def rotation(q: np.ndarray) -> np.ndarray:
        return np.asarray(rotation_matrix(*q[3:6]), dtype=float)

    spin = (rotation(pose + eps * rates) - rotation(pose - eps * rates)) / (2 * eps) @ rotation(pose).T
    return np.array([spin[2, 1], spin[0, 2], spin[1, 0]])


@pytest.mark.parametrize("friction", [True, False])
@pytest.mark.parametrize("loaded", [False, True])
def test_power_balance_dE_dt_equals_actuator_plus_friction_power(
    functions: StewartModel, friction: bool, loaded: bool
) -> None:
    """d(K + U)/dt along the motion = F . L' + P_friction + f . v + m . w: checks M, N (eq. 10), G and the wrench."""
    model = StewartPlatformModel(PlatformParameters(friction=friction, I_pod_axial=0.008), functions)
    rng = np.random.default_rng(8)
    eps = 1e-6
    for pose, rates in random_states(20, seed=8):
        forces = rng.normal(size=6) * 5
        wrench = rng.normal(size=6) * (3.0 if loaded else 0.0)
        qdd = model.forward_dynamics(pose, rates, forces, wrench)
        ahead = sum(model.energy(pose + eps * rates, rates + eps * qdd))
        behind = sum(model.energy(pose - eps * rates, rates - eps * qdd))
        rate_of_energy = (ahead - behind) / (2 * eps)
        wrench_power = wrench[:3] @ rates[:3] + wrench[3:] @ _angular_velocity(pose, rates)
        power = forces @ model.leg_rates(pose, rates) + model.friction_power(pose, rates) + wrench_power
        assert rate_of_energy == pytest.approx(power, abs=1e-6 * (1 + abs(power)))


def test_friction_power_is_never_positive(model: StewartPlatformModel) -> None:
    powers = []
    for speed in (1e-4, 1e-2, 0.3, 3.0):
        for pose, rates in random_states(40, seed=9, speed=speed):
            powers.append(model.friction_power(pose, rates))
    assert max(powers) <= 0.0
    assert min(powers) < -1e-3  # friction does act


def test_friction_switch_removes_every_friction_term(functions: StewartModel) -> None:
    model = StewartPlatformModel(PlatformParameters(friction=False), functions)
    for pose, rates in random_states(5, seed=10):
        assert model.friction_power(pose, rates) == 0.0


def test_pod_spin_enters_the_kinetic_energy(functions: StewartModel) -> None:
    """K(I_axial) - K(0) = sum over the 12 pods of 1/2 I_axial (th1' u1 . n)^2."""
    axial = 0.0125
    with_spin = StewartPlatformModel(PlatformParameters(I_pod_axial=axial), functions)
    without = StewartPlatformModel(PlatformParameters(I_pod_axial=0.0), functions)
    legs = _leg_function()
    for pose, rates in random_states(10, seed=11):
        spins = [np.array(v).ravel()[0] for v in legs(pose, rates, with_spin.p)[3::7]]
        expected = sum(0.5 * axial * 2 * spin**2 for spin in spins)
        assert expected > 0
        difference = with_spin.energy(pose, rates)[0] - without.energy(pose, rates)[0]
        assert difference == pytest.approx(expected, rel=1e-10)


def _energy_drift(model: StewartPlatformModel, q0: np.ndarray, qd0: np.ndarray, duration: float) -> float:
    plant = Plant(model, q0=q0, qd0=qd0, stroke_is_error=False)
    start = sum(model.energy(plant.pose, plant.rates))
    worst = 0.0
    for _ in range(round(duration / 0.01)):
        plant.step(np.zeros(6), 0.01)
        worst = max(worst, abs(sum(model.energy(plant.pose, plant.rates)) - start))
    return worst / abs(start)


def test_energy_conserved_without_friction_and_forces(functions: StewartModel) -> None:
    """Free flight for 1 s (no gravity) and a toss under gravity for 0.3 s, pods spinning."""
    model = StewartPlatformModel(PlatformParameters(friction=False, gravity=0.0, I_pod_axial=0.0125), functions)
    drift = _energy_drift(model, HOME_POSE, np.array([0.04, -0.03, 0.02, 0.3, -0.2, 0.5]), duration=1.0)
    assert drift < 1e-9, f"relative energy drift over 1 s: {drift:.2e}"
    tossed = StewartPlatformModel(PlatformParameters(friction=False, I_pod_axial=0.0125), functions)
    drift = _energy_drift(tossed, HOME_POSE, np.array([0.05, 0.02, 0.8, 0.2, 0.3, -0.4]), duration=0.3)
    assert drift < 1e-9, f"relative energy drift over 0.3 s with gravity: {drift:.2e}"


def test_friction_only_removes_energy_in_free_motion(functions: StewartModel) -> None:
    model = StewartPlatformModel(PlatformParameters(gravity=0.0), functions)
    plant = Plant(model, qd0=np.array([0.04, -0.03, 0.02, 0.3, -0.2, 0.5]), stroke_is_error=False)
    energies = [model.energy(plant.pose, plant.rates)[0]]
    for _ in range(50):
        plant.step(np.zeros(6), 0.01)
        energies.append(model.energy(plant.pose, plant.rates)[0])
    assert np.all(np.diff(energies) <= 1e-15)
    assert energies[-1] < 0.5 * energies[0]
