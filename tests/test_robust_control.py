"""The NMPC off the nominal case: offset-free tracking, step order, leg-encoder measurement.

Each test runs the controller on the core plant (its compiled step, as the plant FMU runs it)
and bounds the tracking error where the old controller (the paper's bias, no disturbance
model, no delay compensation) is shown to fail the same bound.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from conftest import STEP, nmpc_closed_loop

from stewart_fmu.control.loop_delay import CONFIRMED_STEPS
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.errors import ParameterError, StrokeError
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


@pytest.mark.parametrize(("jacobi", "sensor_delay"), [(True, 0), (False, 1), (False, 2), (True, 1), (True, 2)], ids=str)
def test_the_loop_delay_is_found_and_tracks_as_without_one(
    nmpc_functions: NmpcFunctions, plant_step, jacobi: bool, sensor_delay: int
) -> None:
    def run(settings: NmpcSettings, jacobi: bool, sensor_delay: int) -> dict:
        controller = Nmpc(settings, functions=nmpc_functions)
        return nmpc_closed_loop(
            controller, "circle_osc", 250, True, True, _plant(plant_step), jacobi=jacobi, sensor_delay=sensor_delay
        )

    gauss_seidel = _rms_after_one_second(run(NmpcSettings(), False, 0))
    found = run(NmpcSettings(), jacobi, sensor_delay)
    true_delay = int(jacobi) + sensor_delay
    delays = found["delays"]
    assert np.all(delays[int(0.5 / STEP) :] == true_delay)  # settled within 0.5 s ...
    assert np.count_nonzero(np.diff(delays)) <= 1  # ... in one switch at most
    assert _rms_after_one_second(found) < 1.25 * gauss_seidel
    # What the search is for: told a wrong delay, it tracks far worse or loses the platform.
    try:
        wrong = _rms_after_one_second(run(NmpcSettings(input_delay=0 if true_delay else 1), jacobi, sensor_delay))
    except StrokeError:
        wrong = np.inf
    assert wrong > 20 * gauss_seidel


def test_a_fixed_input_delay_is_kept_and_the_delay_found_reported(nmpc_functions: NmpcFunctions, plant_step):
    controller = Nmpc(NmpcSettings(input_delay=0), functions=nmpc_functions)
    run = nmpc_closed_loop(controller, "circle", 60, True, True, _plant(plant_step), jacobi=True)
    assert np.all(run["delays"] == 0)
    assert int(controller.memory.delay_found) == 1


def test_the_disturbance_estimate_of_a_constant_push_converges_to_its_leg_forces(
    nmpc_functions: NmpcFunctions, plant_step
) -> None:
    push = np.array([5.0, 0, 0, 0, 0, 0])
    controller = Nmpc(functions=nmpc_functions)
    nmpc_closed_loop(controller, "circle", 250, True, True, _plant(plant_step), lambda t: push * (t >= 0.5))
    pose = controller.memory.estimate[:6]
    _, jacobian = controller.functions.legs(np.r_[pose, np.zeros(6)], controller.problem.model_vector)
    # The push is the generalised force [5 N, 0, ...] on the pose; the legs' forces d give J^T d.
    generalised = np.asarray(jacobian).T @ controller.memory.estimate[12:18]
    assert np.abs(generalised - push).max() < 0.05
    assert np.abs(controller.memory.estimate[18:]).max() < 5.0  # its rate, N/s: settled near zero


NOMINAL_PROCESS_NOISE = {
    "process_noise_velocity": 1e-6,
    "process_noise_angular_rate": 1e-6,
    "process_noise_disturbance": 1e-4,
    "process_noise_disturbance_rate": 0.0,
}
"""A filter that knows the run is nominal: the model is exact, no force disturbs it."""


def _innovations(controller: Nmpc, plant: Plant, deviations: np.ndarray) -> np.ndarray:
    """The filter's innovations over a run with white measurement noise, after 1 s, in units of the noise."""
    rng = np.random.default_rng(11)
    innovations = []

    def sensors(controller: Nmpc, plant: Plant) -> np.ndarray:
        measured = np.r_[plant.pose, plant.rates] + deviations * rng.standard_normal(12)
        prior = controller.memory.predicted_state  # the filter's prediction of this measurement
        if prior is not None:
            innovations.append((measured - prior) / deviations)
        return measured

    run = nmpc_closed_loop(controller, "circle", 600, True, True, plant, sense=sensors)
    assert _rms_after_one_second(run) < 3e-4  # (20 um of position noise)
    return np.array(innovations)[int(1.0 / STEP) :]


def _lag_correlations(innovations: np.ndarray, lags: int = 5) -> np.ndarray:
    """Autocorrelation of each channel (columns) at lags 1 .. ``lags`` (rows)."""
    return np.array([[np.corrcoef(c[:-lag], c[lag:])[0, 1] for c in innovations.T] for lag in range(1, lags + 1)])


def test_the_kalman_filter_innovation_is_white_on_a_nominal_run(nmpc_functions: NmpcFunctions, plant_step) -> None:
    noise = {"noise_position": 2e-5, "noise_angle": 5e-5, "noise_velocity": 2e-3, "noise_angular_rate": 5e-3}
    deviations = np.repeat(list(noise.values()), 3)
    settings = NmpcSettings(**noise, **NOMINAL_PROCESS_NOISE)
    consistent = _innovations(Nmpc(settings, functions=nmpc_functions), _plant(plant_step), deviations)
    bound = 4 / np.sqrt(len(consistent))  # white: every autocorrelation within 4 standard errors of zero
    assert np.abs(_lag_correlations(consistent)).max() < bound
    assert np.all(np.abs(consistent.std(axis=0) - 1) < 0.2)  # and as large as the noise: the prior is sharp
    # The defaults are ready for disturbances that a nominal run does not have: a gain above the
    # optimum, whose innovation overcorrects (negatively correlated from one sample to the next);
    # told no noise at all, the filter passes it on.
    ready = _innovations(Nmpc(NmpcSettings(**noise), functions=nmpc_functions), _plant(plant_step), deviations)
    assert _lag_correlations(ready)[0].min() < -bound
    untold = _innovations(Nmpc(functions=nmpc_functions), _plant(plant_step), deviations)
    assert np.abs(_lag_correlations(untold)).max() > bound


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


def test_the_filter_told_the_encoder_noise_tracks_within_30_um(nmpc_functions: NmpcFunctions, plant_step):
    def encoders(rng: np.random.Generator, previous: list[np.ndarray]) -> Callable[[Nmpc, Plant], np.ndarray]:
        def measure(controller: Nmpc, plant: Plant) -> np.ndarray:
            lengths = plant.leg_lengths + rng.normal(scale=10e-6, size=6)
            rates = (lengths - previous[-1]) / STEP if previous else np.zeros(6)  # a 100 Hz difference
            previous.append(lengths)
            return controller.state_from_legs(lengths, rates)

        return measure

    def rms(settings: NmpcSettings) -> float:
        controller = Nmpc(settings, functions=nmpc_functions)
        sense = encoders(np.random.default_rng(5), [])
        run = nmpc_closed_loop(controller, "circle_osc", 300, True, True, _plant(plant_step), sense=sense)
        assert np.all(run["status"] == 0)
        return _rms_after_one_second(run)

    told = rms(NmpcSettings(legs_only=True, noise_leg=10e-6, leg_rates_from_lengths=True))
    assert told < 3e-5
    # Weighing the differenced rates as white noise of their own (what they are not) tracks worse.
    assert rms(NmpcSettings(legs_only=True, noise_leg=10e-6, noise_leg_rate=np.sqrt(2) * 10e-6 / STEP)) > 2 * told


def test_snapshot_keeps_the_estimator_and_the_forces_in_the_loop(nmpc_functions: NmpcFunctions, plant_step):
    controller = Nmpc(functions=nmpc_functions)
    nmpc_closed_loop(controller, "circle", 30, True, True, _plant(plant_step, PAYLOAD), jacobi=True)
    saved = controller.snapshot()
    assert np.abs(saved["disturbance"]).max() > 0.01  # it has learned something
    twin = Nmpc(functions=nmpc_functions)
    twin.restore(saved)
    kept = ("disturbance", "estimate", "covariance", "gain", "forces_out", "hypothesis_scores", "loop_delay")
    for name in kept:
        assert np.array_equal(getattr(twin.memory, name), getattr(controller.memory, name)), name
    state = np.r_[HOME_POSE, np.zeros(6)]
    assert np.array_equal(
        twin.step(state, HOME_POSE, np.zeros(6)).force, controller.step(state, HOME_POSE, np.zeros(6)).force
    )


def test_the_hypotheses_are_not_predicted_once_the_delay_is_kept(nmpc_functions: NmpcFunctions, plant_step):
    # Jacobi order: the search finds its sample of delay, keeps it after CONFIRMED_STEPS clear
    # steps, and from then on predicts and scores no hypothesis (nothing would read them).
    controller = Nmpc(functions=nmpc_functions)
    run = nmpc_closed_loop(controller, "circle", CONFIRMED_STEPS + 40, True, True, _plant(plant_step), jacobi=True)
    memory = controller.memory
    assert int(memory.delay_confirmed) >= CONFIRMED_STEPS and run["delays"][-1] == 1
    assert memory.hypothesis_predictions is None and memory.predicted_inverse is None  # (prepared for the next step)
    scores = memory.hypothesis_scores.copy()
    state = np.r_[HOME_POSE, np.zeros(6)]
    controller.step(state, HOME_POSE, np.zeros(6))
    controller.prepare_next()
    assert np.array_equal(memory.hypothesis_scores, scores) and memory.hypothesis_predictions is None
    assert np.max(np.abs(run["errors"][-20:])) < 1e-4  # and it still tracks
