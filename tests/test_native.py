"""The native plant FMU (C, no Python at run time) against the PythonFMU plant and in a plain C host."""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
import numpy as np
import pandas as pd
import pytest
from conftest import (
    Fmi3Host,
    built_from_sources,
    expect_fmi2_error,
    needed_libraries,
    reference_scenario,
    wine_environment,
    wine_program,
)
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario, swap_fmus
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, LEG_RATE_NAMES, POSE_NAMES, RATE_NAMES, WRENCH_NAMES
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS, scenario_xml
from stewart_fmu.studies.robustness import robustness_xml

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="the native FMU needs gcc")
HOST_SOURCE = Path(__file__).parent / "c_host" / "native_host.c"


@pytest.fixture(scope="module")
def native(fmu_dir: Path) -> Path:
    return fmu_dir / "StewartPlatformNative.fmu"


@pytest.fixture(scope="module")
def native3(fmu_dir: Path) -> Path:
    return fmu_dir / "StewartPlatformNative3.fmu"


def _described(path: Path) -> dict:
    return {
        v.valueReference: (v.name, v.type, v.causality, v.variability, v.initial, v.start, v.unit, v.description)
        for v in read_model_description(str(path)).modelVariables
    }


def test_native_fmu_is_valid_and_has_the_python_plants_interface(native: Path, fmu_dir: Path) -> None:
    assert validate_fmu(str(native)) == []
    assert _described(native) == _described(fmu_dir / "StewartPlatform.fmu")
    description = read_model_description(str(native))
    assert description.coSimulation.modelIdentifier == "StewartPlatformNative"
    assert description.coSimulation.canGetAndSetFMUstate and description.coSimulation.canSerializeFMUstate
    with zipfile.ZipFile(native) as archive:
        names = set(archive.namelist())
    assert {"sources/fmi2_layer.c", "sources/plant_functions.c", "binaries/linux64/StewartPlatformNative.so"} <= names
    assert not any(name.startswith("resources/") for name in names)  # no Python code, no requirements


def test_native_binary_needs_only_libc_and_libm(native: Path, tmp_path: Path) -> None:
    folder = Path(fmpy.extract(str(native), unzipdir=str(tmp_path / "native")))
    assert needed_libraries(folder / "binaries" / "linux64" / "StewartPlatformNative.so") == {"libm.so.6", "libc.so.6"}


@pytest.mark.parametrize("name", ["circle_osc_nmpc", "circle_osc_sine_nmpc"])
def test_native_plant_closes_the_nmpc_loop_as_the_python_plant_does(
    tmp_path: Path, fmu_dir: Path, native: Path, name: str
) -> None:
    # Trajectory II with the NMPC for 2 s; the sine case also drives the wrench inputs from 1 s.
    text = robustness_xml(name, str(fmu_dir)) if "sine" in name else scenario_xml("circle_osc", "nmpc", str(fmu_dir))
    (tmp_path / name).mkdir()
    (tmp_path / name / SSD_FILE).write_text(text)
    python = Master(load_scenario(tmp_path / name), progress=False).run(2.0)
    scenario = load_scenario(tmp_path / name)
    swap_fmus(scenario, {"platform": native})
    ours = Master(scenario, progress=False).run(2.0)
    columns = [c for c in python.columns if c not in WALL_TIME_COLUMNS]
    assert list(ours.columns) == list(python.columns)
    assert np.abs(ours[columns].to_numpy() - python[columns].to_numpy()).max() < 1e-12
    assert np.ptp(ours["platform.x"]) > 0.01


@pytest.mark.parametrize(
    "bad",
    [
        {"L_max": 0.39999999999},  # below L_min: the cross-field checks print Python's repr
        {"d_upper_pod": 0.400000001},
        {"I_platform_xx": 1.23456789},
        {"I_pod_axial": 0.0250000123},
        {"m_platform": 12345.678},
        {"x0": float("nan")},
    ],
)
def test_native_plant_refuses_bad_parameters_with_the_python_plants_message(
    native: Path, fmu_dir: Path, bad: dict[str, float]
) -> None:
    messages = []
    for fmu in (native, fmu_dir / "StewartPlatform.fmu"):
        host = FmuHost(fmu, f"messages_{fmu.stem}")
        try:
            host.enter_initialization(**bad)
            messages.append(expect_fmi2_error(host, host.slave.exitInitializationMode))
        finally:
            host.close()
    assert messages[0] == messages[1] and messages[0] and " | " not in messages[0], messages


def test_native_plant_refuses_bad_input_and_stays_usable(native: Path) -> None:
    host = FmuHost(native, "native_bad")
    try:
        host.enter_initialization(m_platform=-1.0)
        expect_fmi2_error(
            host, host.slave.exitInitializationMode, "m_platform = -1 kg is out of range; allowed range (0, 10000] kg"
        )
    finally:
        host.close()
    host = FmuHost(native, "native_usable")
    try:
        host.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.8662))
        host.set(F2=float("nan"))
        expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01), "F2 = nan is not finite")
        # a fixed parameter after initialization; an unknown value reference
        expect_fmi2_error(host, lambda: host.set(stroke_limit_is_error=False), "stroke_limit_is_error")
        expect_fmi2_error(host, lambda: host.slave.setReal([999], [1.0]), "999")
        host.set(F2=3.8662)
        host.slave.doStep(0.0, 0.01)  # still usable
        host.set(**dict.fromkeys(FORCE_NAMES, 20.0))
        before = host.get(*POSE_NAMES)

        def push_out() -> None:
            for k in range(200):  # pushed up and out of the stroke
                host.slave.doStep(0.01 * (k + 1), 0.01)

        expect_fmi2_error(host, push_out, "is outside the stroke")
        assert host.get(*POSE_NAMES) != before and np.isfinite(host.get(*POSE_NAMES)).all()
    finally:
        host.close()


def test_native_fmu_state_round_trips_and_refuses_a_foreign_one(native: Path, fmu_dir: Path) -> None:
    host = FmuHost(native, "native_state")
    other = FmuHost(fmu_dir / "StewartPlatform.fmu", "python_state")
    try:
        host.initialize()
        other.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.9))
        host.slave.doStep(0.0, 0.01)
        saved = host.slave.serializeFMUstate(host.slave.getFMUstate())
        then = host.get(*POSE_NAMES, *RATE_NAMES)
        host.slave.doStep(0.01, 0.01)
        assert host.get(*POSE_NAMES, *RATE_NAMES) != then
        host.slave.setFMUstate(host.slave.deSerializeFMUstate(saved))
        assert host.get(*POSE_NAMES, *RATE_NAMES) == then
        foreign = other.slave.serializeFMUstate(other.slave.getFMUstate())
        expect_fmi2_error(
            host, lambda: host.slave.deSerializeFMUstate(foreign), "not a state saved by StewartPlatformNative"
        )
    finally:
        host.close()
        other.close()


def _assert_host_ran_the_core_plants_steps(command: list[str], env: dict[str, str]) -> None:
    """Run the C host (tests/c_host/native_host.c) and compare the states it prints with the core plant's."""
    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    states = {
        line.split()[0]: np.array(line.split()[1:], dtype=float)
        for line in run.stdout.splitlines()
        if line[:2] in ("a ", "b ")
    }
    # The same steps on the core plant: static forces for 1 s (a), with a 0.2 N push along x (b).
    for name, push in (("a", 0.0), ("b", 0.2)):
        plant = Plant(StewartPlatformModel())
        for _ in range(100):
            plant.step(np.full(6, 3.8662107), 0.01, [push, 0, 0, 0, 0, 0])
        assert np.abs(states[name] - plant.state).max() < 1e-12, name


def test_a_plain_c_host_runs_it_with_an_empty_environment_and_valgrind_finds_nothing(
    native: Path, tmp_path: Path
) -> None:
    folder = Path(fmpy.extract(str(native), unzipdir=str(tmp_path / "native")))
    host = tmp_path / "native_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-O1", f"-I{headers}", str(HOST_SOURCE), "-o", str(host), "-ldl", "-lm"], check=True)
    binary = str(folder / "binaries" / "linux64" / "StewartPlatformNative.so")
    guid = read_model_description(str(native)).guid
    _assert_host_ran_the_core_plants_steps([str(host), binary, guid], {})
    if shutil.which("valgrind") is not None:
        checked = subprocess.run(
            ["valgrind", "-q", "--error-exitcode=9", "--leak-check=full", str(host), binary, guid],
            env={},
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert checked.returncode == 0, checked.stderr


def test_the_source_fmu_builds_from_its_sources_alone(native: Path, tmp_path: Path) -> None:
    folder = built_from_sources(native, tmp_path)
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", folder)
    os.replace(rebuilt.with_suffix(".zip"), rebuilt)
    results = []
    for fmu in (native, rebuilt):
        host = FmuHost(fmu, f"native_{fmu.stem}")
        try:
            host.initialize(I_pod_axial=0.01)
            host.set(**dict.fromkeys(FORCE_NAMES, 3.87), Fz_ext=0.1)
            for k in range(50):
                host.slave.doStep(0.01 * k, 0.01)
            results.append(host.get(*POSE_NAMES, *RATE_NAMES))
        finally:
            host.close()
    assert np.abs(np.array(results[0]) - np.array(results[1])).max() < 1e-12


def test_fmi3_variant_is_valid_and_has_the_python_plants_variables(native3: Path, fmu_dir: Path) -> None:
    assert validate_fmu(str(native3)) == []
    python = {v.name: v for v in read_model_description(str(fmu_dir / "StewartPlatform.fmu")).modelVariables}
    ours = {v.name: v for v in read_model_description(str(native3)).modelVariables}
    assert set(ours) - set(python) == {"time"}  # FMI 3.0's independent variable
    for name, variable in python.items():
        other = ours[name]
        assert (other.valueReference, other.causality, other.unit, other.description) == (
            variable.valueReference,
            variable.causality,
            variable.unit,
            variable.description,
        ), name
        assert other.type == ("Boolean" if variable.type == "Boolean" else "Float64"), name
        if variable.causality != "output" and variable.type == "Boolean":
            assert str(other.start).lower() == str(variable.start).lower(), name
        elif variable.causality != "output":
            assert float(other.start) == float(variable.start), name
    with zipfile.ZipFile(native3) as archive:
        names = set(archive.namelist())
    assert {
        "sources/buildDescription.xml",
        "sources/fmi3_layer.c",
        "binaries/x86_64-linux/StewartPlatformNative3.so",
    } <= names
    with zipfile.ZipFile(native3) as archive:  # (fmpy checked it against FMI 3.0's schema as it read it)
        build = ElementTree.fromstring(archive.read("sources/buildDescription.xml"))
    assert [library.get("name") for library in build.iter("Library")] == ["m"]  # the math library the C calls


def test_fmi3_variant_replays_the_python_plants_closed_loop(tmp_path: Path, fmu_dir: Path, native3: Path) -> None:
    # The PythonFMU plant in the NMPC loop with the 1 Hz sine force from 1 s; its recorded inputs
    # replayed into the FMI 3.0 plant give its recorded outputs at every step.
    name = "circle_osc_sine_nmpc"
    (tmp_path / name).mkdir()
    (tmp_path / name / SSD_FILE).write_text(robustness_xml(name, str(fmu_dir)))
    frame = Master(load_scenario(tmp_path / name), progress=False).run(2.0)
    inputs = [f"platform.{n}" for n in FORCE_NAMES + WRENCH_NAMES]
    outputs = POSE_NAMES + RATE_NAMES + LEG_NAMES + LEG_RATE_NAMES
    host = Fmi3Host(native3, "replay")
    try:
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        got = [host.get(*outputs)]
        for k in range(len(frame) - 1):
            host.set(**dict(zip(FORCE_NAMES + WRENCH_NAMES, frame[inputs].to_numpy()[k + 1], strict=True)))
            host.slave.doStep(0.01 * k, 0.01)
            got.append(host.get(*outputs))
    finally:
        host.close()
    expected = frame[[f"platform.{n}" for n in outputs]].to_numpy()
    assert np.abs(np.array(got) - expected).max() < 1e-12
    assert np.abs(frame[inputs[6:]].to_numpy()).max() > 1.0  # the wrench did act


def test_the_master_runs_the_fmi3_plant_as_the_fmi2_one_and_from_a_mixed_archive(
    tmp_path: Path, fmu_dir: Path, native: Path, native3: Path, capsys: pytest.CaptureFixture
) -> None:
    from stewart_fmu.cli import main

    folder = reference_scenario(tmp_path, "circle_osc", "nmpc", fmu_dir)
    runs = {}
    for plant in (native, native3):
        scenario = load_scenario(folder)
        swap_fmus(scenario, {"platform": plant})
        runs[plant.stem] = Master(scenario, progress=False).run(0.5)
    fmi2, fmi3 = runs.values()
    columns = [c for c in fmi2.columns if c not in WALL_TIME_COLUMNS]
    assert list(fmi3.columns) == list(fmi2.columns)
    assert np.abs(fmi3[columns].to_numpy() - fmi2[columns].to_numpy()).max() < 1e-12
    # An .ssp archive with the FMI 3.0 plant beside FMI 2.0 controllers runs from the command line,
    archive = tmp_path / "mixed.ssp"
    assert main(["export-ssp", str(folder), "--fmu", f"platform={native3}", "--out", str(archive)]) == 0
    command = ["run", str(archive), "--stop-time", "0.5", "--no-progress", "--out", str(tmp_path / "out")]
    assert main(command) == 0
    written = pd.read_csv(tmp_path / "out" / "results.csv")
    assert np.abs(written[columns].to_numpy() - fmi2[columns].to_numpy()).max() < 1e-12
    # and its refusals reach the user as one line, its own message.
    capsys.readouterr()
    assert main([*command[:-1], str(tmp_path / "bad"), "--set", "platform.m_platform=-1"]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "fmi3" in error[0] and "m_platform = -1" in error[0]


def test_fmi3_variant_refuses_bad_input_and_keeps_its_state(native3: Path) -> None:
    host = Fmi3Host(native3, "bad3")
    try:
        host.slave.enterInitializationMode()
        host.set(L_max=0.3)  # shorter than L_min
        with pytest.raises(Exception, match="status 3"):
            host.slave.exitInitializationMode()
        assert any("L_max = 0.3 m must be greater than L_min = 0.4 m" in text for _, text in host.messages)
    finally:
        host.close()
    host = Fmi3Host(native3, "usable3")
    try:
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.9), Mz_ext=float("inf"))
        with pytest.raises(Exception, match="status 3"):
            host.slave.doStep(0.0, 0.01)
        assert host.messages[-1] == (3, "fmi3DoStep: Mz_ext = inf is not finite; allowed: a finite real number")
        host.set(Mz_ext=0.0)
        host.slave.doStep(0.0, 0.01)
        saved = host.slave.serializeFMUState(host.slave.getFMUState())
        then = host.get(*POSE_NAMES, *RATE_NAMES, "time")
        host.slave.doStep(0.01, 0.01)
        host.slave.setFMUState(host.slave.deserializeFMUState(saved))
        assert host.get(*POSE_NAMES, *RATE_NAMES, "time") == then
    finally:
        host.close()


def test_fmi3_source_fmu_builds_from_its_build_description(native3: Path, tmp_path: Path) -> None:
    folder = built_from_sources(native3, tmp_path)
    assert (folder / "binaries" / "x86_64-linux" / "StewartPlatformNative3.so").is_file()


_INPUTS = FORCE_NAMES + WRENCH_NAMES
_OUTPUTS = POSE_NAMES + RATE_NAMES + LEG_NAMES + LEG_RATE_NAMES


@pytest.mark.parametrize("step", [0.01, 0.03])  # one piece, and three chained
def test_directional_derivatives_are_those_of_the_step(native: Path, step: float) -> None:
    """d(outputs after a step)/d(inputs) along a seed, against central differences of fmi2DoStep."""
    host = FmuHost(native, "derivatives")
    try:
        host.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.9), Fx_ext=0.3, My_ext=-0.05)
        for k in range(10):
            host.slave.doStep(step * k, step)
        inputs = [host.variables[n].valueReference for n in _INPUTS]
        outputs = [host.variables[n].valueReference for n in _OUTPUTS]
        seed = np.random.default_rng(2).normal(size=12)
        derivative = np.array(host.slave.getDirectionalDerivative(outputs, inputs, list(seed)))
        now, held = host.slave.getFMUstate(), np.array(host.get(*_INPUTS))
        ends = []
        for sign in (1, -1):
            host.slave.setFMUstate(now)
            host.slave.setReal(inputs, list(held + sign * 1e-4 * seed))
            host.slave.doStep(10 * step, step)
            ends.append(np.array(host.get(*_OUTPUTS)))
        differences = (ends[0] - ends[1]) / 2e-4
        # (central differences of step 1e-4 are good to about 1e-8 relative here; a wrong chain is off by O(1))
        assert np.abs(derivative - differences).max() < 1e-7 * np.abs(differences).max()
        assert np.abs(differences).max() > 1e-3
        expect_fmi2_error(  # an input is not an unknown
            host,
            lambda: host.slave.getDirectionalDerivative(inputs[:1], inputs, list(seed)),
            "the unknowns must be outputs",
        )
    finally:
        host.close()


def test_fmi3_directional_derivatives_equal_the_fmi2_variants(native: Path, native3: Path) -> None:
    seed = list(np.random.default_rng(3).normal(size=12))
    two = FmuHost(native, "derivatives2")
    three = Fmi3Host(native3, "derivatives3")
    try:
        two.initialize()
        three.slave.enterInitializationMode()
        three.slave.exitInitializationMode()
        for host in (two, three):
            host.set(**dict.fromkeys(FORCE_NAMES, 3.9), Fz_ext=0.5)
            host.slave.doStep(0.0, 0.01)
        inputs = [three.references[n] for n in _INPUTS]
        outputs = [three.references[n] for n in _OUTPUTS]
        assert three.slave.getDirectionalDerivative(outputs, inputs, seed) == two.slave.getDirectionalDerivative(
            outputs, inputs, seed
        )
    finally:
        two.close()
        three.close()


@pytest.mark.skipif(
    shutil.which("x86_64-w64-mingw32-gcc") is None or wine_program() is None, reason="needs mingw-w64 and wine"
)
def test_the_win64_binary_runs_the_c_host_under_wine_with_the_linux_numbers(native: Path, tmp_path: Path) -> None:
    folder = Path(fmpy.extract(str(native), unzipdir=str(tmp_path / "native")))
    dll = folder / "binaries" / "win64" / "StewartPlatformNative.dll"
    imports = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True).stdout
    assert {line.split()[-1] for line in imports.splitlines() if "DLL Name" in line} == {"KERNEL32.dll", "msvcrt.dll"}
    host = tmp_path / "native_host.exe"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["x86_64-w64-mingw32-gcc", "-O1", f"-I{headers}", str(HOST_SOURCE), "-o", str(host)], check=True)
    guid = read_model_description(str(native)).guid
    wine = wine_environment(tmp_path)
    _assert_host_ran_the_core_plants_steps([wine_program(), str(host), str(dll), guid], wine)
