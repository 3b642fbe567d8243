"""The NMPC off the nominal case: offset-free tracking, step order, leg-encoder measurement.

Each test runs the controller on the core plant (its compiled step, as the plant FMU runs it)
and bounds the tracking error where the old controller (the paper's bias, no disturbance
model, no delay compensation) is shown to fail the same bound.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import STEP, nmpc_closed_loop

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.errors import ParameterError
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant, compile_step, load_step
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel

PAYLOAD = PlatformParameters(
    m_platform=1.95, c_prismatic=2.0, f_coulomb_prismatic=0.4, tau_coulomb_universal=0.01, tau_coulomb_spherical=0.01
)
"""The issue's hard case: 30 % more platform mass and every friction doubled."""
PAPER = NmpcSettings(offset_free=False, bias_correction=True)
"""The controller as the paper has it: the bias of eqs. 13-14, no disturbance model."""


@pytest.fixture(scope="module")
def plant_step():
    library, message = compile_step(StewartPlatformModel().functions, COMPILE_CACHE)
    return None if library is None else load_step(library)


def _plant(plant_step, params: PlatformParameters | None = None) -> Plant:
    return Plant(StewartPlatformModel(params), step_function=plant_step)


def _rms_after_one_second(run: dict) -> float:
    return float(np.sqrt(np.mean(run["errors"][int(1.0 / STEP) :] ** 2)))


def test_offset_free_nmpc_tracks_a_heavier_platform_with_more_friction(nmpc_functions: NmpcFunctions, plant_step):
    runs = {
        name: nmpc_closed_loop(
            Nmpc(settings, functions=nmpc_functions), "circle_osc", 300, True, True, _plant(plant_step, PAYLOAD)
        )
        for name, settings in (("offset_free", NmpcSettings()), ("paper", PAPER))
    }
    assert _rms_after_one_second(runs["offset_free"]) < 1e-4
    assert _rms_after_one_second(runs["paper"]) > 1e-3  # the bias alone leaves millimetres
    assert np.abs(runs["offset_free"]["forces"]).max() <= 20.0


def test_a_constant_push_leaves_no_steady_error_and_is_recovered_from_quickly(
    nmpc_functions: NmpcFunctions, plant_step
):
    def push(t: float) -> np.ndarray:
        return np.array([5.0, 0, 0, 0, 0, 0]) * (t >= 1.0)

    runs = {
        name: nmpc_closed_loop(
            Nmpc(settings, functions=nmpc_functions), "circle", 400, True, True, _plant(plant_step), push
        )
        for name, settings in (("offset_free", NmpcSettings()), ("paper", PAPER))
    }
    last_second = slice(300, 400)
    assert runs["offset_free"]["errors"][last_second].mean() < 3e-5
    assert runs["paper"]["errors"][last_second].mean() > 3e-4  # a steady offset
    after_push = runs["offset_free"]["errors"][100:]
    assert after_push.max() > 1e-4  # the push is felt ...
    assert np.flatnonzero(after_push > 1e-4)[-1] * STEP < 0.5  # ... and gone within 0.5 s


def test_the_input_delay_setting_makes_jacobi_order_as_good_as_gauss_seidel(nmpc_functions: NmpcFunctions, plant_step):
    def rms(settings: NmpcSettings, jacobi: bool) -> float:
        controller = Nmpc(settings, functions=nmpc_functions)
        return _rms_after_one_second(
            nmpc_closed_loop(controller, "circle_osc", 250, True, True, _plant(plant_step), jacobi=jacobi)
        )

    gauss_seidel = rms(NmpcSettings(), jacobi=False)
    delayed = rms(NmpcSettings(input_delay=1), jacobi=True)
    undelayed = rms(NmpcSettings(), jacobi=True)
    assert delayed < 2 * gauss_seidel
    assert undelayed > 20 * gauss_seidel  # why the run warns about the setting


def test_forward_kinematics_recovers_the_state_from_the_leg_encoders(nmpc_functions: NmpcFunctions) -> None:
    model = StewartPlatformModel()
    controller = Nmpc(functions=nmpc_functions)
    rng = np.random.default_rng(3)
    for _ in range(10):
        pose = HOME_POSE + np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)]
        rates = rng.normal(size=6) * 0.2
        state = controller.state_from_legs(model.leg_lengths(pose), model.leg_rates(pose, rates))
        assert np.abs(state[:6] - pose).max() < 1e-11
        assert np.abs(state[6:] - rates).max() < 1e-9


def test_leg_lengths_of_no_pose_are_refused_with_the_measurement(nmpc_functions: NmpcFunctions) -> None:
    controller = Nmpc(functions=nmpc_functions)
    with pytest.raises(ParameterError, match=r"L1 .. L6 = \[0.1, 2, 0.1, 2, 0.1, 2\] m"):
        controller.state_from_legs([0.1, 2.0] * 3, np.zeros(6))
    with pytest.raises(ParameterError, match="dL3 = nan"):
        controller.state_from_legs(StewartPlatformModel().leg_lengths(HOME_POSE), [0, 0, np.nan, 0, 0, 0])


def test_legs_only_measurement_with_encoder_noise_tracks_within_a_fifth_of_a_millimetre(
    nmpc_functions: NmpcFunctions, plant_step
):
    rng = np.random.default_rng(5)
    previous: list[np.ndarray] = []

    def encoders(controller: Nmpc, plant: Plant) -> np.ndarray:
        lengths = plant.leg_lengths + rng.normal(scale=10e-6, size=6)
        rates = (lengths - previous[-1]) / STEP if previous else np.zeros(6)  # a 100 Hz difference
        previous.append(lengths)
        return controller.state_from_legs(lengths, rates)

    run = nmpc_closed_loop(
        Nmpc(functions=nmpc_functions), "circle_osc", 300, True, True, _plant(plant_step), sense=encoders
    )
    assert _rms_after_one_second(run) < 2e-4
    assert np.all(run["status"] == 0)


def test_snapshot_keeps_the_disturbance_and_the_committed_forces(nmpc_functions: NmpcFunctions, plant_step):
    settings = NmpcSettings(input_delay=1)
    controller = Nmpc(settings, functions=nmpc_functions)
    nmpc_closed_loop(controller, "circle", 30, True, True, _plant(plant_step, PAYLOAD), jacobi=True)
    saved = controller.snapshot()
    assert np.abs(saved["disturbance"]).max() > 0.01  # it has learned something
    twin = Nmpc(settings, functions=nmpc_functions)
    twin.restore(saved)
    for name in ("disturbance", "committed", "predicted_state"):
        assert np.array_equal(getattr(twin.memory, name), getattr(controller.memory, name))
    state = np.r_[HOME_POSE, np.zeros(6)]
    assert np.array_equal(
        twin.step(state, HOME_POSE, np.zeros(6)).force, controller.step(state, HOME_POSE, np.zeros(6)).force
    )
