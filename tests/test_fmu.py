"""The built StewartPlatform FMU: validation, model description, agreement with the core, bad input."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pandas as pd
import pytest
from conftest import FMI2_ERROR, expect_fmi2_error, without_member
from fmpy import read_model_description
from fmpy.fmi2 import fmi2Warning
from fmpy.validation import validate_fmu

from stewart_fmu.cosim.host import FMICallException, FmuHost
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES, RATE_NAMES, WRENCH_NAMES

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plant_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "StewartPlatform.fmu"


def test_fmu_passes_fmpy_validate(plant_fmu: Path) -> None:
    assert validate_fmu(str(plant_fmu)) == []


def test_model_description_has_contract_variables_with_units(plant_fmu: Path) -> None:
    description = read_model_description(str(plant_fmu))
    variables = {v.name: v for v in description.modelVariables}
    for name in FORCE_NAMES:
        assert variables[name].causality == "input" and variables[name].unit == "N"
    for name in (*POSE_NAMES, *RATE_NAMES, *LEG_NAMES, *(f"dL{i}" for i in range(1, 7))):
        assert variables[name].causality == "output"
        assert variables[name].unit, name
    for name in PlatformParameters.names():
        assert variables[name].causality == "parameter", name
    for name in ("x0", "y0", "z0", "roll0", "pitch0", "yaw0", "vx0", "vy0", "vz0", "droll0", "dpitch0", "dyaw0"):
        assert variables[name].causality == "parameter"
    assert float(variables["z0"].start) == 0.5
    assert all(v.description for v in description.modelVariables)
    assert variables["base_angle_1"].unit == "deg"


def test_outputs_are_initial_unknowns_without_dependencies(plant_fmu: Path) -> None:
    import zipfile

    with zipfile.ZipFile(plant_fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        names = archive.namelist()
    initial = root.find("ModelStructure/InitialUnknowns")
    outputs = root.find("ModelStructure/Outputs")
    assert len(initial) == len(outputs) == 24
    assert all(unknown.get("dependencies") == "" for unknown in initial)
    assert "resources/requirements.txt" in names
    assert "resources/stewart_fmu/model/dynamics.py" in names  # carries the project code


def _sample_forces(n: int) -> np.ndarray:
    t = np.arange(n) * 0.01
    return 3.8662 + 0.2 * np.sin(2 * np.pi * t[:, None] + np.arange(6)[None, :])


@pytest.mark.parametrize("loaded", [False, True], ids=["unloaded", "wrench"])
def test_fmu_trajectory_equals_core_plant(plant_fmu: Path, loaded: bool) -> None:
    steps = 60
    forces = _sample_forces(steps)
    wrenches = np.zeros((steps, 6))
    if loaded:  # a push and a twist on the platform, changing each step
        wrenches = np.sin(np.arange(steps)[:, None] * 0.1 + np.arange(6)[None, :]) * [2.0, -1.0, 3.0, 0.1, 0.2, -0.1]
    host = FmuHost(plant_fmu)
    try:
        host.initialize(I_pod_axial=0.01)
        fmu_states = []
        for k in range(steps):
            host.set(
                **dict(zip(FORCE_NAMES, forces[k], strict=True)), **dict(zip(WRENCH_NAMES, wrenches[k], strict=True))
            )
            host.slave.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
            fmu_states.append(host.get(*POSE_NAMES, *RATE_NAMES))
    finally:
        host.close()
    from stewart_fmu.model.platform import StewartPlatformModel

    plant = Plant(StewartPlatformModel(PlatformParameters(I_pod_axial=0.01)))
    core_states = [plant.step(forces[k], 0.01, wrenches[k]).copy() for k in range(steps)]
    if loaded:  # the wrench moves the platform away from where the forces alone take it
        unloaded = Plant(StewartPlatformModel(PlatformParameters(I_pod_axial=0.01)))
        alone = [unloaded.step(forces[k], 0.01).copy() for k in range(steps)]
        assert np.max(np.abs(np.array(alone) - np.array(core_states))) > 1e-4
    difference = np.max(np.abs(np.array(fmu_states) - np.array(core_states)))
    assert difference < 1e-12
    assert np.max(np.abs(np.array(core_states)[-1, :6] - [0, 0, 0.5, 0, 0, 0])) > 1e-4  # it did move


def test_nan_force_is_fmi2_error_naming_the_input_and_host_goes_on(plant_fmu: Path) -> None:
    host = FmuHost(plant_fmu, "nan")
    try:
        host.initialize()
        host.set(F2=float("nan"))
        expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01), "F2", "finite")
        assert host.get("z") == [0.5]  # the state was not lost
        host.set(F2=3.8662)
        host.slave.doStep(0.0, 0.01)  # the same instance goes on with good input
    finally:
        host.close()
    second = FmuHost(plant_fmu, "after")
    try:
        second.initialize()
        second.slave.doStep(0.0, 0.01)
    finally:
        second.close()


@pytest.mark.parametrize(
    ("parameters", "words"),
    [
        ({"m_platform": -1.0}, ("m_platform", "allowed range")),
        ({"I_pod_axial": 0.02}, ("I_pod_axial", "0.0125")),
        ({"z0": 0.9}, ("leg", "stroke")),
        ({"L_min": 0.8}, ("L_max",)),
    ],
)
def test_bad_parameter_is_fmi2_error_at_initialization(plant_fmu: Path, parameters: dict, words: tuple) -> None:
    host = FmuHost(plant_fmu, "bad")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.slave.enterInitializationMode()
        host.set(**parameters)
        expect_fmi2_error(host, host.slave.exitInitializationMode, *words)
        expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01), "the FMU is in initialization mode")
        # ... where it stays, usable: with the values set right, it leaves initialization and steps.
        host.set(**{name: float(host.variables[name].start) for name in parameters})
        host.slave.exitInitializationMode()
        host.slave.doStep(0.0, 0.01)
    finally:
        host.close()


def test_leg_leaving_the_stroke_is_fmi2_error_naming_leg_and_time(plant_fmu: Path) -> None:
    host = FmuHost(plant_fmu, "stroke")
    try:
        host.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 20.0))  # pushes the platform up and out of the stroke
        failed_at = None
        for k in range(200):
            try:
                host.slave.doStep(k * 0.01, 0.01)
            except FMICallException as error:
                assert error.status == FMI2_ERROR
                failed_at = k
                break
        assert failed_at is not None
        text = " | ".join(host.errors())
        assert "leg" in text and "stroke" in text and f"t = {(failed_at + 1) * 0.01:.4f} s" in text, text
        lengths = host.get(*LEG_NAMES)
        assert max(lengths) <= 0.75  # the outputs hold the last state inside the stroke
    finally:
        host.close()


def test_stroke_as_warning_when_asked(plant_fmu: Path) -> None:
    host = FmuHost(plant_fmu, "warn")
    try:
        host.initialize(stroke_limit_is_error=False)
        host.set(**dict.fromkeys(FORCE_NAMES, 20.0))
        for k in range(40):
            host.slave.doStep(k * 0.01, 0.01)
        assert max(host.get(*LEG_NAMES)) > 0.75
        assert any(status == fmi2Warning and "stroke" in text for status, text in host.messages)
    finally:
        host.close()


def test_fmpy_command_line_runs_the_sample_input(plant_fmu: Path, tmp_path: Path) -> None:
    output = tmp_path / "out.csv"
    command = [
        sys.executable,
        "-m",
        "fmpy.cli",
        "simulate",
        str(plant_fmu),
        "--input-file",
        str(REPO / "examples" / "plant_forces.csv"),
        "--stop-time",
        "2",
        "--output-file",
        str(output),
    ]
    run = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    assert "missing input" not in run.stdout + run.stderr  # the sample file has every input
    frame = pd.read_csv(output)
    assert frame["time"].iloc[-1] == pytest.approx(2.0)
    assert len(frame) == 201
    legs = frame[list(LEG_NAMES)].to_numpy()
    assert np.all((legs >= 0.40) & (legs <= 0.75))


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_fmu_libraries_touch_no_freed_memory_when_the_host_exits(fmu_dir: Path) -> None:
    # PythonFMU 0.7.0's library resets a freed std::shared_ptr at process exit (status_shim.c
    # says how the shim prevents it); glibc aborts only some of the runs that do it, with
    # "corrupted double-linked list", but valgrind reports every one.
    script = "import sys; from fmpy import simulate_fmu; print(len(simulate_fmu(sys.argv[1], stop_time=0.05)))"
    result = subprocess.run(
        ["valgrind", "--error-limit=no", sys.executable, "-c", script, str(fmu_dir / "Trajectory.fmu")],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONMALLOC": "malloc"},  # so that valgrind sees Python's allocations
        timeout=600,
        check=False,
    )
    assert result.returncode == 0 and result.stdout.split() == ["6"], result.stderr[-3000:]
    assert "ERROR SUMMARY" in result.stderr
    reports = re.split(r"^==\d+== $", result.stderr, flags=re.MULTILINE)
    in_the_fmu = [r for r in reports if "Invalid" in r and "binaries/linux64" in r]
    assert in_the_fmu == [], in_the_fmu[0]


def test_fmu_without_compiled_step_warns_and_runs_uncompiled(plant_fmu: Path, tmp_path: Path) -> None:
    stripped = without_member(plant_fmu, "resources/plant_step.so", tmp_path)
    results = []
    for path in (plant_fmu, stripped):
        host = FmuHost(path, "fallback")
        try:
            host.initialize()
            for k in range(10):
                host.set(**dict(zip(FORCE_NAMES, _sample_forces(10)[k], strict=True)))
                host.slave.doStep(k * 0.01, 0.01)
            results.append(host.get(*POSE_NAMES))
            warnings = host.warnings()
        finally:
            host.close()
    assert any("running uncompiled" in text for text in warnings), warnings
    assert np.allclose(results[0], results[1], rtol=0, atol=1e-13)


def test_tunable_parameter_takes_effect_and_is_checked_mid_run(plant_fmu: Path) -> None:
    heavy = FmuHost(plant_fmu, "heavy")
    light = FmuHost(plant_fmu, "light")
    try:
        for host in (heavy, light):
            host.initialize()
            host.set(**dict.fromkeys(FORCE_NAMES, 3.8662))
            host.slave.doStep(0.0, 0.01)
        heavy.set(m_platform=3.0)  # tunable: changed between steps
        for host in (heavy, light):
            host.slave.doStep(0.01, 0.01)
        assert heavy.get("vz")[0] < light.get("vz")[0] - 1e-3  # the heavier platform sinks faster
        heavy.set(m_platform=-2.0)
        expect_fmi2_error(heavy, lambda: heavy.slave.doStep(0.02, 0.01), "m_platform = -2 kg is out of range")
    finally:
        heavy.close()
        light.close()


def test_rejected_tunable_parameter_stays_rejected(plant_fmu: Path) -> None:
    host = FmuHost(plant_fmu, "rejected")
    try:
        host.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.8662), m_platform=-2.0)
        for _ in range(2):  # every try of the step refuses it, not only the first
            expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01), "m_platform = -2 kg")
    finally:
        host.close()
