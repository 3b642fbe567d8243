"""The plant's RK4 integrator against CVODES at tolerance 1e-12, in a closed loop."""

from __future__ import annotations

import casadi as ca
import numpy as np

from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel


def _leg_pd(model: StewartPlatformModel, state: np.ndarray, t: float, hold: np.ndarray) -> np.ndarray:
    """Leg-space PD towards a moving reference, so the unstable plant stays in its workspace."""
    reference = HOME_POSE + np.array(
        [
            0.05 * np.sin(2 * t),
            0.05 * np.cos(2 * t) - 0.05,
            0.02 * np.sin(4 * t),
            0.05 * np.sin(3 * t),
            0.0,
            0.03 * np.sin(t),
        ]
    )
    error = model.leg_lengths(reference) - model.leg_lengths(state[:6])
    return hold + 300.0 * error - 20.0 * model.leg_rates(state[:6], state[6:])


def test_rk4_plant_matches_tight_tolerance_reference(model: StewartPlatformModel) -> None:
    x, force = ca.SX.sym("x", 12), ca.SX.sym("F", 6)
    reference = ca.integrator(
        "reference",
        "cvodes",
        {"x": x, "p": force, "ode": model.functions.ode(x, force, model.p)},
        0.0,
        0.01,
        {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 100000},
    )
    plant = Plant(model)
    hold = model.static_forces(HOME_POSE)
    exact = plant.state.copy()
    worst = 0.0
    for k in range(100):
        forces = _leg_pd(model, plant.state, k * 0.01, hold)
        exact = np.array(reference(x0=plant.state, p=forces)["xf"]).ravel()  # one step from the same state
        plant.step(forces, 0.01)
        worst = max(worst, float(np.max(np.abs(plant.state[:6] - exact[:6]))))
    assert worst < 1e-8, f"largest one-step pose error {worst:.2e}"
    # and the accumulated error of a whole second, both driven by the same force sequence
    plant_b = Plant(model)
    exact = plant_b.state.copy()
    worst_run = 0.0
    for k in range(100):
        forces = _leg_pd(model, plant_b.state, k * 0.01, hold)
        exact = np.array(reference(x0=exact, p=forces)["xf"]).ravel()
        plant_b.step(forces, 0.01)
        worst_run = max(worst_run, float(np.max(np.abs(plant_b.state[:6] - exact[:6]))))
    assert worst_run < 1e-6, f"largest pose error over 1 s {worst_run:.2e}"
    assert np.max(np.abs(plant_b.pose - HOME_POSE)) > 0.01  # it really moved


def test_long_step_is_split_into_nominal_steps(model: StewartPlatformModel) -> None:
    hold = model.static_forces(HOME_POSE) + 0.1
    one = Plant(model)
    one.step(hold, 0.05)
    five = Plant(model)
    for _ in range(5):
        five.step(hold, 0.01)
    assert np.allclose(one.state, five.state, atol=1e-14)
