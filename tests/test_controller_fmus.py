"""The Trajectory, Disturbance, Sensors, PID and NMPC FMUs through fmpy: validation, contract variables, cores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import expect_fmi2_error, without_member
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_FILE, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.pid import PidSettings
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import HOME_POSE
from stewart_fmu.names import (
    DISTURBANCE_NAMES,
    DISTURBANCE_RATE_NAMES,
    ESTIMATE_NAMES,
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    PLANT_OUTPUT_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
    WRENCH_NAMES,
)
from stewart_fmu.trajectories import get_trajectory

CONTRACT = {
    "Trajectory": ((), REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES),
    "PID": (REFERENCE_POSE_NAMES + LEG_NAMES + LEG_RATE_NAMES, FORCE_NAMES),
    "NMPC": (
        REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES + POSE_NAMES + RATE_NAMES + LEG_NAMES + LEG_RATE_NAMES,
        FORCE_NAMES
        + ("solve_time", "preparation_time", "status", "loop_delay", "loop_delay_found", "reference_lead")
        + DISTURBANCE_NAMES
        + DISTURBANCE_RATE_NAMES
        + ESTIMATE_NAMES,
    ),
    "Disturbance": ((), WRENCH_NAMES),
    "Sensors": (PLANT_OUTPUT_NAMES, tuple(f"{name}_measured" for name in PLANT_OUTPUT_NAMES)),
}


@pytest.mark.parametrize("name", list(CONTRACT))
def test_fmu_is_valid_and_has_the_contract_variables(fmu_dir: Path, name: str) -> None:
    fmu = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(fmu)) == []
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    inputs, outputs = CONTRACT[name]
    assert sorted(n for n, v in variables.items() if v.causality == "input") == sorted(inputs)
    assert sorted(n for n, v in variables.items() if v.causality == "output") == sorted(outputs)
    assert all(v.description for v in variables.values())
    for variable in variables.values():
        if variable.type == "Real" and variable.causality in ("input", "output"):
            assert variable.unit, variable.name


def test_controller_fmus_expose_every_setting_as_a_parameter(fmu_dir: Path) -> None:
    nmpc = {v.name for v in read_model_description(str(fmu_dir / "NMPC.fmu")).modelVariables}
    assert set(NmpcSettings.names()) | set(PlatformParameters.names()) <= nmpc
    pid = {v.name for v in read_model_description(str(fmu_dir / "PID.fmu")).modelVariables}
    assert set(PidSettings.names()) | {"r_base", "platform_angle_6", "L_max"} <= pid


def test_trajectory_fmu_outputs_the_reference(fmu_dir: Path) -> None:
    host = FmuHost(fmu_dir / "Trajectory.fmu", "reference")
    try:
        host.initialize(trajectory="eight_osc")
        expected_pose, expected_rate, _ = get_trajectory("eight_osc").evaluate([0.0, 0.01, 0.02])
        got = [host.get(*REFERENCE_POSE_NAMES, *REFERENCE_RATE_NAMES)]
        for k in range(2):
            host.slave.doStep(k * 0.01, 0.01)
            got.append(host.get(*REFERENCE_POSE_NAMES, *REFERENCE_RATE_NAMES))
        assert np.allclose(got, np.hstack([expected_pose, expected_rate]), rtol=0, atol=1e-15)
    finally:
        host.close()


def test_unknown_trajectory_is_fmi2_error_listing_the_names_and_host_goes_on(fmu_dir: Path) -> None:

    bad = FmuHost(fmu_dir / "Trajectory.fmu", "bad_reference")
    try:
        expect_fmi2_error(
            bad,
            lambda: bad.initialize(trajectory="square"),
            "trajectory = 'square' is unknown; allowed: circle, circle_osc",
        )
    finally:
        bad.close()
    good = FmuHost(fmu_dir / "Trajectory.fmu", "good_reference")
    try:
        good.initialize(trajectory="circle")
        assert good.get("y_ref") == [0.07]
    finally:
        good.close()


def _nmpc_inputs(k: int) -> dict[str, float]:
    pose, rate, _ = get_trajectory("circle").evaluate((k + 1) * 0.01)
    state = np.r_[HOME_POSE, np.zeros(6)] + 0.001 * k
    names = REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES + POSE_NAMES + RATE_NAMES
    return dict(zip(names, np.r_[pose[0], rate[0], state], strict=True))


@pytest.mark.parametrize("initial_inputs", [False, True])
def test_nmpc_fmu_equals_the_core_controller(
    fmu_dir: Path, nmpc_functions: NmpcFunctions, initial_inputs: bool
) -> None:
    core = Nmpc(NmpcSettings(horizon=10), functions=nmpc_functions)
    host = FmuHost(fmu_dir / "NMPC.fmu", "nmpc")
    try:
        host.enter_initialization(horizon=10)
        if initial_inputs:  # set in initialization mode: the FMU prepares its first step from them
            host.set(**_nmpc_inputs(0))
            values = list(_nmpc_inputs(0).values())
            core.prepare(values[12:], values[:6], values[6:12])
        host.slave.exitInitializationMode()
        for k in range(5):
            inputs = _nmpc_inputs(k)
            host.set(**inputs)
            host.slave.doStep(k * 0.01, 0.01)
            values = list(inputs.values())
            expected = core.step(values[12:], values[:6], values[6:12])
            assert np.allclose(host.get(*FORCE_NAMES), expected.force, rtol=0, atol=1e-9)
            assert host.slave.getInteger([host.variables["status"].valueReference]) == [0]
            assert host.get("solve_time")[0] > 0 and host.get("preparation_time")[0] > 0
    finally:
        host.close()


def test_nmpc_fmu_without_compiled_library_warns_and_gives_the_same_forces(fmu_dir: Path, tmp_path: Path) -> None:
    stripped = without_member(fmu_dir / "NMPC.fmu", f"resources/{LIBRARY_FILE}", tmp_path)
    forces = []
    for path in (fmu_dir / "NMPC.fmu", stripped):
        host = FmuHost(path, "nmpc_fallback")
        try:
            host.initialize(horizon=5)
            for k in range(2):
                host.set(**_nmpc_inputs(k))
                host.slave.doStep(k * 0.01, 0.01)
            forces.append(host.get(*FORCE_NAMES))
            warnings = host.warnings()
        finally:
            host.close()
    assert any("running uncompiled" in text for text in warnings), warnings
    assert np.allclose(forces[0], forces[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("fmu", "parameters", "words"),
    [
        ("NMPC", {"horizon": 1}, "horizon = 1"),
        ("NMPC", {"F_max": -3.0}, "F_max = -3"),
        ("NMPC", {"m_platform": -1.0}, "m_platform = -1"),
        ("PID", {"kp": float("nan")}, "kp = nan"),
    ],
)
def test_bad_controller_parameter_is_fmi2_error(fmu_dir: Path, fmu: str, parameters: dict, words: str) -> None:

    host = FmuHost(fmu_dir / f"{fmu}.fmu", f"bad_{fmu}")
    try:
        expect_fmi2_error(host, lambda: host.initialize(**parameters), words)
    finally:
        host.close()


def test_nan_input_to_the_nmpc_is_fmi2_error_naming_it(fmu_dir: Path) -> None:

    host = FmuHost(fmu_dir / "NMPC.fmu", "nmpc_nan")
    try:
        host.initialize(horizon=5)
        host.set(**{**_nmpc_inputs(0), "droll": float("nan")})
        expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01), "droll = nan")
        host.set(**_nmpc_inputs(0))
        host.slave.doStep(0.0, 0.01)  # the instance goes on
    finally:
        host.close()


@pytest.mark.parametrize(
    ("changes", "step", "words"),
    [
        ({"z_ref": 0.9}, 0.01, "is outside the workspace: leg 1 would be 0.9"),
        ({"vy_ref": 1e154}, 0.01, "vy_ref = 1e+154 m/s is out of range; allowed range [-10, 10] m/s"),
        ({}, 0.02, "step size = 0.02 s differs from the NMPC's sample_time = 0.01 s"),
        ({}, -0.01, "step size = -0.01 s is out of range"),
    ],
)
def test_nmpc_rejects_a_reference_outside_the_workspace_and_a_wrong_step(
    fmu_dir: Path, changes: dict, step: float, words: str
) -> None:

    host = FmuHost(fmu_dir / "NMPC.fmu", "nmpc_bad_step")
    try:
        host.initialize(horizon=5)
        host.set(**{**_nmpc_inputs(0), **changes})
        expect_fmi2_error(host, lambda: host.slave.doStep(0.0, step), words)
    finally:
        host.close()


def test_every_fmu_declares_that_it_can_save_and_serialize_its_state(fmu_dir: Path) -> None:
    for name in ("StewartPlatform", *CONTRACT):
        co_simulation = read_model_description(str(fmu_dir / f"{name}.fmu")).coSimulation
        assert co_simulation.canGetAndSetFMUstate and co_simulation.canSerializeFMUstate, name
