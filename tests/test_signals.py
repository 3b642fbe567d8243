"""The external wrench and the sensors: their cores, and their FMUs against the cores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import expect_fmi2_error

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.errors import ParameterError
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import PLANT_OUTPUT_NAMES, WRENCH_NAMES
from stewart_fmu.signals.disturbance import DisturbanceSettings, WrenchDisturbance
from stewart_fmu.signals.sensors import Sensors, SensorSettings

STEP = 0.01


def _wrenches(settings: DisturbanceSettings, steps: int) -> np.ndarray:
    disturbance = WrenchDisturbance(settings)
    return np.array([disturbance.step(k * STEP, STEP) for k in range(steps)])


def _true_channels(rng: np.random.Generator) -> np.ndarray:
    model = StewartPlatformModel()
    pose = HOME_POSE + rng.uniform(-0.02, 0.02, 6)
    rates = rng.normal(size=6) * 0.1
    return np.concatenate([pose, rates, model.leg_lengths(pose), model.leg_rates(pose, rates)])


def test_a_step_acts_from_its_start_time_on_its_axes_only() -> None:
    wrench = _wrenches(DisturbanceSettings(profile=1, amplitude_Fx=5.0, amplitude_Mz=-0.5, start_time=0.5), 100)
    times = (np.arange(100) + 1) * STEP
    before, after = wrench[times < 0.5 - 1e-9], wrench[times >= 0.5 - 1e-9]
    assert not before.any()
    assert np.array_equal(after, np.tile([5.0, 0, 0, 0, 0, -0.5], (len(after), 1)))


def test_a_sine_has_its_amplitude_and_frequency() -> None:
    wrench = _wrenches(DisturbanceSettings(profile=2, amplitude_Fy=3.0, frequency=2.0), 400)
    times = (np.arange(400) + 1) * STEP
    assert np.allclose(wrench[:, 1], 3.0 * np.sin(2 * np.pi * 2.0 * times), atol=1e-12)
    assert not np.delete(wrench, 1, axis=1).any()


def test_the_random_profile_is_seeded_band_limited_and_has_its_standard_deviation() -> None:
    settings = DisturbanceSettings(profile=3, amplitude_Fx=2.0, amplitude_Fz=0.5, frequency=5.0, seed=7)
    wrench = _wrenches(settings, 20000)
    assert np.array_equal(wrench, _wrenches(settings, 20000))  # the same seed, the same numbers
    assert not np.array_equal(wrench, _wrenches(DisturbanceSettings(**{**vars(settings), "seed": 8}), 20000))
    assert np.std(wrench[:, 0]) == pytest.approx(2.0, rel=0.1)
    assert np.std(wrench[:, 2]) == pytest.approx(0.5, rel=0.1)
    # First-order low-pass at 5 Hz: the lag-one correlation is exp(-2 pi 5 Hz 0.01 s), far from white noise's 0.
    x = wrench[:, 0]
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(np.exp(-2 * np.pi * 5.0 * STEP), abs=0.03)


def test_a_disturbance_snapshot_restores_the_random_sequence() -> None:
    disturbance = WrenchDisturbance(DisturbanceSettings(profile=3, amplitude_Fx=1.0, seed=3))
    for k in range(10):
        disturbance.step(k * STEP, STEP)
    saved = disturbance.snapshot()
    ahead = [disturbance.step((10 + k) * STEP, STEP).copy() for k in range(5)]
    disturbance.restore(saved)
    again = [disturbance.step((10 + k) * STEP, STEP).copy() for k in range(5)]
    assert np.array_equal(ahead, again)


def test_disturbance_settings_out_of_range_name_the_parameter() -> None:
    with pytest.raises(ParameterError, match="profile = 4"):
        DisturbanceSettings(profile=4)
    with pytest.raises(ParameterError, match="frequency"):
        DisturbanceSettings(frequency=0.0)


def test_sensors_without_noise_or_delay_pass_every_value_through_exactly() -> None:
    rng = np.random.default_rng(1)
    sensors = Sensors(SensorSettings())
    for _ in range(5):
        values = _true_channels(rng)
        assert np.array_equal(sensors.measure(values, STEP), values)


def test_sensor_noise_has_its_standard_deviation_on_its_channels_only() -> None:
    rng = np.random.default_rng(2)
    values = _true_channels(rng)
    sensors = Sensors(SensorSettings(noise_leg=1e-5, noise_angle=1e-4, seed=4))
    errors = np.array([sensors.measure(values, STEP) - values for _ in range(4000)])
    assert np.std(errors[:, 12:18]) == pytest.approx(1e-5, rel=0.05)
    assert np.std(errors[:, 3:6]) == pytest.approx(1e-4, rel=0.05)
    untouched = np.r_[0:3, 6:12, 18:24]
    assert not errors[:, untouched].any()


def test_encoder_resolution_and_leg_rates_from_the_lengths() -> None:
    model = StewartPlatformModel()
    sensors = Sensors(SensorSettings(leg_resolution=1e-4, leg_rates_from_lengths=True))
    previous = None
    for k in range(5):
        pose = HOME_POSE + np.r_[0.001 * k, 0, 0.0003 * k, 0, 0, 0]
        values = np.concatenate([pose, np.zeros(6), model.leg_lengths(pose), np.full(6, 9.0)])
        measured = sensors.measure(values, STEP)
        lengths = measured[12:18]
        assert np.allclose(lengths / 1e-4, np.round(lengths / 1e-4), atol=1e-6)
        assert np.abs(lengths - values[12:18]).max() <= 0.5e-4 + 1e-12
        if previous is not None:
            assert np.allclose(measured[18:24], (lengths - previous) / STEP)
        previous = lengths


def test_sensor_delay_gives_the_measurement_of_whole_samples_before() -> None:
    rng = np.random.default_rng(3)
    sensors = Sensors(SensorSettings(delay_samples=3))
    inputs = [_true_channels(rng) for _ in range(8)]
    outputs = [sensors.measure(values, STEP) for values in inputs]
    for k, output in enumerate(outputs):
        assert np.array_equal(output, inputs[max(0, k - 3)])


def test_sensors_refuse_a_non_finite_channel_by_name() -> None:
    values = _true_channels(np.random.default_rng(4))
    values[14] = np.nan
    with pytest.raises(ParameterError, match="L3 = nan"):
        Sensors(SensorSettings()).measure(values, STEP)


def test_disturbance_fmu_gives_the_core_wrench(fmu_dir: Path) -> None:
    bindings = {"profile": 3, "amplitude_Fx": 2.0, "amplitude_My": 0.1, "frequency": 3.0, "seed": 5, "start_time": 0.05}
    host = FmuHost(fmu_dir / "Disturbance.fmu", "disturbance")
    try:
        host.initialize(**bindings)
        got = []
        for k in range(30):
            host.slave.doStep(k * STEP, STEP)
            got.append(host.get(*WRENCH_NAMES))
    finally:
        host.close()
    expected = _wrenches(DisturbanceSettings(**bindings), 30)
    assert np.array_equal(np.array(got), expected)
    assert expected[-1].any()


def test_sensors_fmu_gives_the_core_measurement(fmu_dir: Path) -> None:
    bindings = {
        "noise_leg": 1e-5,
        "noise_velocity": 1e-3,
        "leg_rates_from_lengths": True,
        "delay_samples": 1,
        "seed": 2,
    }
    rng = np.random.default_rng(6)
    inputs = [_true_channels(rng) for _ in range(10)]
    host = FmuHost(fmu_dir / "Sensors.fmu", "sensors")
    measured = [f"{name}_measured" for name in PLANT_OUTPUT_NAMES]
    try:
        host.enter_initialization(**bindings)
        host.set(**dict(zip(PLANT_OUTPUT_NAMES, inputs[0], strict=True)))
        assert host.get(*measured) == list(inputs[0])  # in initialization: the inputs, without noise
        host.slave.exitInitializationMode()
        got = []
        for k, values in enumerate(inputs):
            host.set(**dict(zip(PLANT_OUTPUT_NAMES, values, strict=True)))
            host.slave.doStep(k * STEP, STEP)
            got.append(host.get(*measured))
    finally:
        host.close()
    core = Sensors(SensorSettings(**bindings))
    assert np.array_equal(np.array(got), np.array([core.measure(values, STEP) for values in inputs]))


def test_a_bad_sensor_setting_is_an_fmi2_error_naming_it(fmu_dir: Path) -> None:
    host = FmuHost(fmu_dir / "Sensors.fmu", "bad_sensors")
    try:
        host.enter_initialization(noise_leg=-1.0)
        expect_fmi2_error(host, host.slave.exitInitializationMode, "noise_leg = -1")
    finally:
        host.close()
