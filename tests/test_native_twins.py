"""The native PID and Trajectory FMUs (C, FMI 2.0 and 3.0) against their PythonFMU twins, and ``--native``."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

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
    robustness_scenario,
    run_loop,
    run_omsimulator_or_skip,
    wine_environment,
    wine_program,
)
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from loop_host_build import build_loop_host

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.ssp import SSD_FILE, Scenario, ScenarioError, load_scenario
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    NATIVE_TWINS,
    PLANT_OUTPUT_NAMES,
    POSE_NAMES,
    REFERENCE_POSE_NAMES,
)
from stewart_fmu.native.build import VARIANTS
from stewart_fmu.native.twins import TWINS
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS
from stewart_fmu.studies.robustness import CASES
from stewart_fmu.trajectories import TRAJECTORIES

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="the native FMUs need gcc")
CONTROLLER_TWINS = [name for name, variant in VARIANTS.items() if variant.twin.twin != "StewartPlatform"]
HOME_LEG = 0.6191  # m, about each leg's length at home (only its order of magnitude matters here)


def _described(path: Path) -> dict:
    return {
        v.valueReference: (v.name, v.causality, v.variability, v.start, v.unit, v.description)
        for v in read_model_description(str(path)).modelVariables
        if v.name != "time"  # FMI 3.0's independent variable
    }


def test_the_twin_table_names_every_twin_the_command_line_knows() -> None:
    assert tuple(TWINS) == NATIVE_TWINS
    assert {f"{name}Native{suffix}" for name in NATIVE_TWINS for suffix in ("", "3")} == set(VARIANTS)


@pytest.mark.parametrize("name", CONTROLLER_TWINS)
def test_each_twin_is_valid_and_has_its_python_fmus_interface(name: str, fmu_dir: Path) -> None:
    fmu, variant = fmu_dir / f"{name}.fmu", VARIANTS[name]
    python = fmu_dir / f"{variant.twin.twin}.fmu"
    assert validate_fmu(str(fmu)) == []
    ours, theirs = _described(fmu), _described(python)
    assert ours.keys() == theirs.keys()
    for reference, (variable, causality, variability, start, unit, text) in theirs.items():
        other = dict(zip(("name", "causality", "variability", "start", "unit", "text"), ours[reference], strict=True))
        assert (other["name"], other["causality"], other["unit"], other["text"]) == (variable, causality, unit, text)
        if not variant.fmi3:
            assert other["variability"] == variability, variable
        if causality != "output":  # starts: FMI 3.0 spells them its own way
            assert str(other["start"]).lower() == str(start).lower() or float(other["start"]) == float(start), variable
    description = read_model_description(str(fmu))
    assert description.coSimulation.modelIdentifier == name
    assert description.coSimulation.canGetAndSetFMUstate and description.coSimulation.canSerializeFMUstate
    with zipfile.ZipFile(fmu) as archive:
        members = set(archive.namelist())
    assert {f"sources/{source}" for source in variant.sources} <= members
    assert not any(member.startswith("resources/") for member in members)  # no Python code


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_native_binary_needs_only_libc_and_libm_and_exports_only_fmi(
    name: str, fmu_dir: Path, tmp_path: Path
) -> None:
    folder = Path(fmpy.extract(str(fmu_dir / f"{name}.fmu"), unzipdir=str(tmp_path / name)))
    binary = folder / "binaries" / VARIANTS[name].platform / f"{name}.so"
    assert needed_libraries(binary) == {"libm.so.6", "libc.so.6"}
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(binary)], text=True, capture_output=True, check=True)
    exported = [line.split()[-1] for line in symbols.stdout.splitlines()]
    prefix = "fmi3" if VARIANTS[name].fmi3 else "fmi2"
    assert exported and all(symbol.startswith(prefix) for symbol in exported), exported


def _pid_loop(tmp_path: Path, fmu_dir: Path, trajectory: str, stop_time: float, twins: str | None) -> pd.DataFrame:
    """The PID scenario of ``trajectory``: PythonFMU FMUs, or every one on its native twin (``twins``: "", "3")."""
    scenario = load_scenario(reference_scenario(tmp_path, trajectory, "pid", fmu_dir))
    if twins == "":
        assert use_native_twins(scenario) == []  # the PID loop has a twin for every component
    elif twins == "3":
        for component in scenario.components:
            component.source = component.source.with_name(f"{component.source.stem}Native3.fmu")
    return Master(scenario, progress=False).run(stop_time)


@pytest.mark.parametrize("trajectory", list(TRAJECTORIES))
def test_the_all_native_pid_loop_gives_the_python_loops_numbers(tmp_path: Path, fmu_dir: Path, trajectory: str) -> None:
    # Trajectory, PID and plant, all native (FMI 2.0), against all PythonFMU, 20 s: the same
    # algorithm in the same operations, so only rounding may differ (measured: none).
    python = _pid_loop(tmp_path, fmu_dir, trajectory, 20.0, None)
    native = _pid_loop(tmp_path, fmu_dir, trajectory, 20.0, "")
    assert list(native.columns) == list(python.columns) and len(native) == 2001
    forces = [f"controller.{name}" for name in FORCE_NAMES]
    assert np.abs(native[forces].to_numpy() - python[forces].to_numpy()).max() < 1e-8  # N
    poses = [c for c in python.columns if c.startswith(("platform.", "trajectory.")) and c not in WALL_TIME_COLUMNS]
    assert np.abs(native[poses].to_numpy() - python[poses].to_numpy()).max() < 1e-9  # m, rad, m/s
    assert np.ptp(native["platform.x"]) > 0.1  # it moved: about the 0.14 m of the trajectory


def test_the_fmi3_twins_close_the_pid_loop_as_the_fmi2_ones(tmp_path: Path, fmu_dir: Path) -> None:
    fmi2 = _pid_loop(tmp_path, fmu_dir, "eight_osc", 3.0, "")
    fmi3 = _pid_loop(tmp_path, fmu_dir, "eight_osc", 3.0, "3")
    assert np.abs(fmi3.to_numpy() - fmi2.to_numpy()).max() < 1e-12


def _error_of(fmu: Path, at_initialization: dict, at_step: dict | None) -> str:
    """What the FMU logs when initialized with ``at_initialization`` (and stepped after setting ``at_step``)."""
    host = FmuHost(fmu, f"bad_{fmu.stem}")
    try:
        if at_step is None:
            host.enter_initialization(**at_initialization)
            return expect_fmi2_error(host, host.slave.exitInitializationMode)
        host.initialize(**at_initialization)
        host.set(**dict(zip(REFERENCE_POSE_NAMES, (0.0, 0.0, 0.5, 0.0, 0.0, 0.0), strict=True)))
        host.set(**dict.fromkeys(LEG_NAMES, HOME_LEG), **dict.fromkeys(LEG_RATE_NAMES, 0.0))
        host.set(**at_step)
        message = expect_fmi2_error(host, lambda: host.slave.doStep(0.0, 0.01))
        host.set(**dict(zip(REFERENCE_POSE_NAMES, (0.0, 0.0, 0.5, 0.0, 0.0, 0.0), strict=True)))
        host.set(**dict.fromkeys(LEG_NAMES, HOME_LEG), **dict.fromkeys(LEG_RATE_NAMES, 0.0))
        host.slave.doStep(0.0, 0.01)  # still usable
        assert np.isfinite(host.get(*FORCE_NAMES)).all()
        return message
    finally:
        host.close()


@pytest.mark.parametrize(
    ("twin", "at_initialization", "at_step"),
    [
        ("PID", {"kp": -1.0}, None),
        ("PID", {"F_limit": 0.0}, None),
        ("PID", {"L_max": 0.3}, None),  # below L_min
        ("PID", {"r_base": float("nan")}, None),
        ("PID", {}, {"y_ref": float("nan")}),
        ("PID", {}, {"L3": 2.0}),  # beyond twice L_max: not this machine
        ("PID", {}, {"dL1": -200.0}),
        ("PID", {}, {"pitch_ref": 1.5}),
        ("Trajectory", {"trajectory": "square"}, None),
        ("Trajectory", {"trajectory_number": 5}, None),
        ("Trajectory", {"amplitude_scale": 2.5}, None),
        ("Trajectory", {"amplitude_scale": float("inf")}, None),
    ],
)
def test_each_twin_refuses_bad_input_with_its_python_twins_message(
    fmu_dir: Path, twin: str, at_initialization: dict, at_step: dict | None
) -> None:
    native = _error_of(fmu_dir / f"{twin}Native.fmu", at_initialization, at_step)
    python = _error_of(fmu_dir / f"{twin}.fmu", at_initialization, at_step)
    assert native == python and native, (native, python)


def test_an_unreachable_reference_names_the_leg_as_the_python_pid_does(fmu_dir: Path) -> None:
    # The message ends with the pose, which numpy prints its own way: the rest is the same.
    messages = [_error_of(fmu_dir / f"{fmu}.fmu", {}, {"z_ref": 1.2}) for fmu in ("PIDNative", "PID")]
    assert messages[0].split(" at pose")[0] == messages[1].split(" at pose")[0]
    assert "is outside the stroke" in messages[0]


def test_the_fmi3_pid_refuses_bad_input_and_stays_usable(fmu_dir: Path) -> None:
    host = Fmi3Host(fmu_dir / "PIDNative3.fmu", "pid3")
    try:
        host.enter_initialization(kp=-5.0)
        with pytest.raises(Exception):  # noqa: B017, PT011 - fmpy raises its own exception type
            host.slave.exitInitializationMode()
        assert any("kp = -5 N/m is out of range" in message for message in host.errors())
        host.set(kp=200.0)
        host.slave.exitInitializationMode()
        host.set(**dict(zip(REFERENCE_POSE_NAMES, (0.0, 0.0, 0.5, 0.0, 0.0, 0.0), strict=True)))
        host.set(**dict.fromkeys(LEG_NAMES, HOME_LEG), **dict.fromkeys(LEG_RATE_NAMES, 0.0))
        host.slave.doStep(0.0, 0.01)
        assert np.isfinite(host.get(*FORCE_NAMES)).all()
    finally:
        host.close()


def _pid_steps(host: FmuHost, steps: range) -> list[list[float]]:
    forces = []
    for k in steps:
        host.set(x_ref=0.01 * np.sin(0.3 * k), z_ref=0.5, **{name: HOME_LEG + 1e-4 * k for name in LEG_NAMES})
        host.slave.doStep(0.01 * k, 0.01)
        forces.append(host.get(*FORCE_NAMES))
    return forces


def test_the_native_pid_state_round_trips_instances_are_separate_and_a_foreign_state_is_refused(
    fmu_dir: Path,
) -> None:
    hosts = [FmuHost(fmu_dir / "PIDNative.fmu", f"pid_{k}") for k in range(2)]
    python = FmuHost(fmu_dir / "PID.fmu", "pid_python")
    try:
        hosts[0].initialize()
        hosts[1].initialize(kp=50.0, saturate=True, F_limit=1.0)
        python.initialize()
        _pid_steps(hosts[0], range(0, 20))
        other = _pid_steps(hosts[1], range(0, 20))
        saved = hosts[0].slave.serializeFMUstate(hosts[0].slave.getFMUstate())
        later = _pid_steps(hosts[0], range(20, 40))
        hosts[0].slave.setFMUstate(hosts[0].slave.deSerializeFMUstate(saved))
        assert _pid_steps(hosts[0], range(20, 40)) == later  # the integrators and the last reference came back
        assert np.abs(np.array(other)).max() <= 1.0 < np.abs(np.array(later)).max()  # each its own gains
        assert np.abs(np.array(_pid_steps(python, range(0, 40))[20:]) - np.array(later)).max() < 1e-9  # N
        foreign = python.slave.serializeFMUstate(python.slave.getFMUstate())
        refused = expect_fmi2_error(hosts[0], lambda: hosts[0].slave.deSerializeFMUstate(foreign))
        assert "not a state saved by PIDNative" in refused
    finally:
        for host in (*hosts, python):
            host.close()


def test_the_native_trajectory_publishes_the_reference_in_initialization_and_after_each_step(fmu_dir: Path) -> None:
    for number, name in enumerate(TRAJECTORIES, start=1):
        host = FmuHost(fmu_dir / "TrajectoryNative.fmu", f"trajectory_{name}")
        try:
            host.enter_initialization(trajectory_number=number, amplitude_scale=0.5)
            start = host.get("x_ref", "y_ref", "z_ref")  # read in initialization mode (fmpy's container does)
            host.slave.exitInitializationMode()
            for k in range(7):
                host.slave.doStep(0.01 * k, 0.01)
            pose, rate, _ = TRAJECTORIES[name].scaled(0.5).evaluate([0.0, 0.07])
            assert start == pytest.approx(list(pose[0, :3]), abs=1e-15)
            assert host.get("x_ref", "y_ref", "z_ref", "vx_ref", "vz_ref") == pytest.approx(
                [*pose[1, :3], rate[1, 0], rate[1, 2]], abs=1e-15
            )
        finally:
            host.close()


def test_native_runs_every_component_with_a_twin_on_it_and_says_which_have_none(tmp_path: Path, fmu_dir: Path) -> None:
    scenario = load_scenario(reference_scenario(tmp_path, "circle", "nmpc", fmu_dir))
    assert not use_native_twins(scenario)
    assert {c.name: c.source.name for c in scenario.components} == {
        "trajectory": "TrajectoryNative.fmu",
        "controller": "NMPCNative.fmu",
        "platform": "StewartPlatformNative.fmu",
    }
    scenario = load_scenario(reference_scenario(tmp_path / "own", "circle", "nmpc", fmu_dir))
    own = tmp_path / "MyController.fmu"  # an FMU of the user's own, which has no twin
    own.write_bytes((fmu_dir / "NMPC.fmu").read_bytes())
    next(c for c in scenario.components if c.name == "controller").source = own
    notes = use_native_twins(scenario)
    assert len(notes) == 1 and "controller (MyController.fmu) has no native twin" in notes[0]
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    for name in ("PID", "Trajectory", "StewartPlatform"):
        (lonely / f"{name}.fmu").write_bytes((fmu_dir / f"{name}.fmu").read_bytes())
    scenario = load_scenario(reference_scenario(tmp_path / "other", "circle", "pid", lonely))
    with pytest.raises(ScenarioError, match="TrajectoryNative.fmu is not built"):
        use_native_twins(scenario)


@pytest.mark.parametrize("controller", ["pid", "nmpc"])
def test_the_command_line_runs_a_scenario_natively_and_refuses_it_for_an_ssd_reading_engine(
    tmp_path: Path, fmu_dir: Path, controller: str
) -> None:
    folder = reference_scenario(tmp_path, "eight", controller, fmu_dir)
    command = [sys.executable, "-m", "stewart_fmu.cli", "run", str(folder), "--stop-time", "0.5", "--no-progress"]
    done = subprocess.run([*command, "--native", "--out", str(tmp_path / "native")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    python = subprocess.run([*command, "--out", str(tmp_path / "python")], capture_output=True, text=True)
    assert python.returncode == 0, python.stderr
    ours, theirs = (pd.read_csv(tmp_path / name / "results.csv") for name in ("native", "python"))
    columns = [c for c in theirs.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(ours[columns].to_numpy() - theirs[columns].to_numpy()).max() < 1e-9
    refused = subprocess.run(
        [*command, "--native", "--engine", "ecos", "--out", str(tmp_path / "ecos")], capture_output=True, text=True
    )
    assert refused.returncode != 0 and "export-ssp SCENARIO --native" in refused.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("name", ["PIDNative", "TrajectoryNative3"])
def test_a_twin_builds_from_its_sources_alone(name: str, fmu_dir: Path, tmp_path: Path) -> None:
    folder = built_from_sources(fmu_dir / f"{name}.fmu", tmp_path)
    # what the C loop host needs of it: the math library linked, so no process has to bring it
    assert needed_libraries(folder / "binaries" / VARIANTS[name].platform / f"{name}.so") == {"libm.so.6", "libc.so.6"}


def loop_host(
    tmp_path: Path, fmu_dir: Path, version: int, windows: bool, controller: str = "PID"
) -> tuple[list[str], list[str]]:
    """The C loop host's command (under wine for win64) and its arguments but the last two."""
    host, arguments = build_loop_host(tmp_path, fmu_dir, version, windows, controller)
    return ([wine_program(), str(host)] if windows else [str(host)]), arguments


def assert_the_loop_host_printed_the_masters_run(
    run: subprocess.CompletedProcess, master: pd.DataFrame, tol: float
) -> None:
    assert run.returncode == 0, run.stderr[-2000:]
    printed = np.array([line.split() for line in run.stdout.splitlines()], dtype=float)
    expected = master[[*(f"controller.{n}" for n in FORCE_NAMES), *(f"platform.{n}" for n in POSE_NAMES)]]
    assert printed.shape == (2000, 13) and np.array_equal(printed[:, 0], np.arange(1, 2001))
    assert np.abs(printed[:, 1:] - expected.to_numpy()[1:]).max() < tol


@pytest.mark.parametrize("controller", ["PID", "NMPC"])
@pytest.mark.parametrize("version", [2, 3])
def test_a_plain_c_host_runs_an_all_native_loop_with_the_masters_numbers_and_valgrind_finds_nothing(
    tmp_path: Path, fmu_dir: Path, version: int, controller: str
) -> None:
    command, arguments = loop_host(tmp_path, fmu_dir, version, windows=False, controller=controller)
    number = str(list(TRAJECTORIES).index("circle_osc") + 1)
    run = subprocess.run([*command, *arguments, number, "2000"], env={}, capture_output=True, text=True)
    master = run_loop(reference_scenario(tmp_path, "circle_osc", controller.lower(), fmu_dir), True, 20.0)
    assert_the_loop_host_printed_the_masters_run(run, master, 1e-12)
    if shutil.which("valgrind") is not None:
        checked_steps = "100" if controller == "NMPC" else "300"  # (the NMPC's first second: its first step prepared)
        checked = subprocess.run(
            ["valgrind", "-q", "--error-exitcode=9", "--leak-check=full", *command, *arguments, number, checked_steps],
            env={},
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert checked.returncode == 0, checked.stderr[-3000:]


@pytest.mark.skipif(
    shutil.which("x86_64-w64-mingw32-gcc") is None or wine_program() is None, reason="needs mingw-w64 and wine"
)
@pytest.mark.parametrize("controller", ["PID", "NMPC"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_win64_twins_run_the_loop_host_under_wine_with_the_linux_numbers(
    tmp_path: Path, fmu_dir: Path, version: int, controller: str
) -> None:
    command, arguments = loop_host(tmp_path, fmu_dir, version, windows=True, controller=controller)
    number = str(list(TRAJECTORIES).index("circle_osc") + 1)
    wine = wine_environment(tmp_path)
    run = subprocess.run([*command, *arguments, number, "2000"], env=wine, capture_output=True, text=True, timeout=600)
    folder = reference_scenario(tmp_path, "circle_osc", controller.lower(), fmu_dir)
    master = run_loop(folder, True, 20.0)  # the Linux FMI 2.0 twins in our master
    assert_the_loop_host_printed_the_masters_run(run, master, 1e-9)  # (msvcrt's libm, not glibc's)


def _native_scenario(tmp_path: Path, fmu_dir: Path, trajectory: str, suffix: str, controller: str = "pid") -> Path:
    """A reference scenario with an SSD that names the native twins (``<FMU><suffix>.fmu``)."""
    folder = reference_scenario(tmp_path / f"native{suffix}", trajectory, controller, fmu_dir)
    text = (folder / SSD_FILE).read_text()
    for name in NATIVE_TWINS:
        text = text.replace(f'/{name}.fmu"', f'/{name}{suffix}.fmu"')
    (folder / SSD_FILE).write_text(text)
    return folder


def _run_engine(engine: str, scenario: Scenario, seconds: float) -> pd.DataFrame:
    if engine == "libcosim":
        from stewart_fmu.cosim.libcosim_engine import run_libcosim

        return run_libcosim(scenario, seconds, progress=False)
    if engine == "ecos":
        try:
            import ecospy  # noqa: F401
        except (ImportError, OSError) as error:
            pytest.skip(f"ecos is not available here: {error}")
        from stewart_fmu.cosim.ecos_engine import run_ecos

        return run_ecos(scenario, seconds, progress=False)
    return run_omsimulator_or_skip(scenario, seconds)


@pytest.mark.parametrize(
    ("engine", "suffix", "controller"),
    [
        ("libcosim", "Native", "pid"),
        ("ecos", "Native", "pid"),
        ("omsimulator", "Native", "pid"),
        ("omsimulator", "Native3", "pid"),
        ("libcosim", "Native", "nmpc"),
        ("ecos", "Native", "nmpc"),
        ("omsimulator", "Native", "nmpc"),
        ("omsimulator", "Native3", "nmpc"),
    ],
)
def test_other_engines_run_an_all_native_loop_as_our_master_in_jacobi_order(
    tmp_path: Path, fmu_dir: Path, engine: str, suffix: str, controller: str
) -> None:
    seconds = 20.0
    folder = _native_scenario(tmp_path, fmu_dir, "eight_osc", suffix, controller)
    theirs = _run_engine(engine, load_scenario(folder), seconds)
    scenario = load_scenario(_native_scenario(tmp_path / "ours", fmu_dir, "eight_osc", "Native", controller))
    ours = Master(scenario, "jacobi", progress=False).run(seconds).iloc[1:].reset_index(drop=True)
    assert list(theirs.columns) == list(ours.columns) and len(theirs) == 2000
    compared = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(theirs[compared].to_numpy() - ours[compared].to_numpy()).max() < 1e-9
    assert np.ptp(ours["platform.x"]) > 0.1


@pytest.mark.parametrize("case", list(CASES))
def test_the_all_native_pid_robustness_cases_give_the_python_loops_numbers(
    tmp_path: Path, fmu_dir: Path, case: str
) -> None:
    # Every robustness case of the PID on trajectory IV (noise, delay, push, sine, payload ...),
    # 20 s, every component on its native twin (Disturbance and Sensors too) against PythonFMU.
    # (the PID cannot hold some cases: both stop alike)
    folder = robustness_scenario(tmp_path, f"eight_osc_{case}_pid", fmu_dir)
    python, native = (run_loop(folder, native, 20.0) for native in (False, True))
    assert list(native.columns) == list(python.columns) and len(native) == len(python) > 50
    compared = [c for c in python.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(native[compared].to_numpy() - python[compared].to_numpy()).max() < 1e-9


def _signal_steps(fmu: Path, parameters: dict, steps: int, inputs: Callable[[int], dict]) -> np.ndarray:
    """The outputs of ``steps`` steps of a signal FMU (Disturbance or Sensors), ``inputs(k)`` set before each."""
    host = FmuHost(fmu, f"signal_{fmu.stem}")
    try:
        host.initialize(**parameters)
        outputs = [v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]
        rows = [host.get(*outputs)]
        for k in range(steps):
            host.set(**inputs(k))
            host.slave.doStep(0.01 * k, 0.01)
            rows.append(host.get(*outputs))
        return np.array(rows)
    finally:
        host.close()


@pytest.mark.parametrize(
    ("twin", "parameters"),
    [
        ("Sensors", {"noise_position": 1e-3, "noise_leg": 2e-5, "noise_leg_rate": 1e-4, "seed": 7}),
        ("Sensors", {"noise_leg": 1e-5, "leg_resolution": 1e-5, "leg_rates_from_lengths": True, "delay_samples": 3}),
        ("Sensors", {"noise_angular_rate": 0.01, "delay_samples": 1000, "seed": 2**31 - 1}),
        ("Disturbance", {"profile": 3, "amplitude_Fx": 5.0, "amplitude_Mz": -0.3, "frequency": 2.0, "seed": 11}),
        ("Disturbance", {"profile": 2, "amplitude_Fy": 1.5, "start_time": 0.3, "frequency": 0.7}),
        ("Disturbance", {"profile": 1, "amplitude_Fz": -4.0, "start_time": 1.0}),
    ],
)
def test_the_native_signals_draw_numpys_numbers_as_their_python_twins(
    fmu_dir: Path, twin: str, parameters: dict
) -> None:
    def inputs(k: int) -> dict:
        if twin == "Disturbance":
            return {}
        return {name: 0.5 + 0.01 * np.sin(0.1 * k + i) for i, name in enumerate(PLANT_OUTPUT_NAMES)}

    steps = 1200 if parameters.get("delay_samples", 0) == 1000 else 300
    native, python = (_signal_steps(fmu_dir / f"{twin}{s}.fmu", parameters, steps, inputs) for s in ("Native", ""))
    assert np.array_equal(native, python)  # bit for bit: numpy's generator and ziggurat, the same arithmetic
    assert np.ptp(native[1:], axis=0).max() > 0  # (something moved)
    fmi3 = Fmi3Host(fmu_dir / f"{twin}Native3.fmu", "signal3")
    try:
        fmi3.enter_initialization(**parameters)
        fmi3.slave.exitInitializationMode()
        outputs = [v.name for v in read_model_description(str(fmu_dir / f"{twin}.fmu")).modelVariables]
        outputs = [name for name in outputs if name in _output_names(fmu_dir / f"{twin}.fmu")]
        for k in range(50):
            for name, value in inputs(k).items():
                fmi3.set(**{name: value})
            fmi3.slave.doStep(0.01 * k, 0.01)
        assert fmi3.get(*outputs) == list(native[50])
    finally:
        fmi3.close()


def _output_names(fmu: Path) -> set[str]:
    return {v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"}


@pytest.mark.parametrize(
    ("twin", "at_initialization"),
    [
        ("Sensors", {"delay_samples": 1001}),
        ("Sensors", {"noise_leg": -1e-3}),
        ("Sensors", {"leg_resolution": float("nan")}),
        ("Disturbance", {"profile": 4}),
        ("Disturbance", {"frequency": 0.0}),
        ("Disturbance", {"amplitude_Mx": 2e4}),
    ],
)
def test_the_native_signals_refuse_bad_parameters_with_their_python_twins_message(
    fmu_dir: Path, twin: str, at_initialization: dict
) -> None:
    native = _error_of(fmu_dir / f"{twin}Native.fmu", at_initialization, None)
    python = _error_of(fmu_dir / f"{twin}.fmu", at_initialization, None)
    assert native == python and native, (native, python)


def test_the_native_sensors_refuse_a_nan_input_and_stay_usable(fmu_dir: Path) -> None:
    messages = []
    for fmu in ("SensorsNative", "Sensors"):
        host = FmuHost(fmu_dir / f"{fmu}.fmu", fmu)
        try:
            host.initialize(noise_leg=1e-4)
            host.set(**{**dict.fromkeys(PLANT_OUTPUT_NAMES, 0.5), "dL3": float("nan")})
            messages.append(expect_fmi2_error(host, lambda h=host: h.slave.doStep(0.0, 0.01)))
            host.set(dL3=0.5)
            host.slave.doStep(0.0, 0.01)
            assert np.isfinite(host.get("L1_measured", "dL3_measured")).all()
        finally:
            host.close()
    assert messages[0] == messages[1] == "fmi2DoStep: dL3 = nan is not finite; allowed: a finite real number"


def test_the_sensors_take_absurd_leg_lengths_as_their_python_twin(fmu_dir: Path) -> None:
    """A length too large to count in resolution steps is kept; rates from lengths that overflow are refused.

    (Found by the random bad-input test: 1.8e299 m at a 1e-9 m resolution gave an infinite measurement.)
    """
    messages, kept = [], []
    for fmu in ("SensorsNative", "Sensors"):
        host = FmuHost(fmu_dir / f"{fmu}.fmu", fmu)
        try:
            host.initialize(leg_resolution=1e-9, leg_rates_from_lengths=True)
            host.set(**{**dict.fromkeys(PLANT_OUTPUT_NAMES, 0.5), "L1": 1.8e299})
            host.slave.doStep(0.0, 0.01)
            kept.append(host.get("L1_measured", "L2_measured", "dL1_measured"))
            host.set(L1=-1.7e308)  # from 1.8e299 in 0.01 s: an infinite rate
            messages.append(expect_fmi2_error(host, lambda h=host: h.slave.doStep(0.01, 0.01)))
            host.set(L1=0.5)
            host.slave.doStep(0.01, 0.01)  # still usable
            assert np.isfinite(host.get(*(f"{name}_measured" for name in PLANT_OUTPUT_NAMES))).all()
        finally:
            host.close()
    assert kept[0] == kept[1] and kept[0][0] == 1.8e299 and kept[0][1] == 0.5
    assert messages[0] == messages[1], messages
    assert messages[0].startswith("fmi2DoStep: dL1 from the lengths is not finite: L1 went from 1.8e+299 m")


def test_a_sweep_with_native_runs_its_runs_on_the_twins_with_the_same_metrics(tmp_path: Path, fmu_dir: Path) -> None:
    from stewart_fmu.sweep.check import check_sweep
    from stewart_fmu.sweep.runner import run_sweep
    from stewart_fmu.sweep.spec import load_sweep

    folder = reference_scenario(tmp_path, "circle", "pid", fmu_dir)
    path = tmp_path / "gains.toml"
    path.write_text(f'[sweep]\nscenarios = ["{folder}"]\nstop_time = 2.0\n[grid]\n"controller.kp" = [150.0, 250.0]\n')
    frames = {}
    for native in (False, True):
        sweep = check_sweep(load_sweep(path)).natively(native)
        assert all(run.native == native for run in sweep.runs) and sweep.description()["native"] == native
        frames[native] = run_sweep(sweep, tmp_path / f"out_{native}", workers=1, progress=False, say=lambda _: None)
    python, ours = (frames[k].sort_values("controller.kp").reset_index(drop=True) for k in (False, True))
    assert set(python["run_id"]).isdisjoint(ours["run_id"])  # a native run is another run (its own results)
    assert (ours["status"] == "completed").all()
    metrics = ["rms_position_error_m", "max_abs_force_N"]
    assert np.abs(ours[metrics].to_numpy() - python[metrics].to_numpy()).max() < 1e-12
