"""The native NMPC FMU (C, FMI 2.0 and 3.0) against its PythonFMU twin: closed loops, messages, state, tuning."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import (
    Fmi3Host,
    built_from_sources,
    expect_fmi2_error,
    reference_scenario,
    robustness_scenario,
    run_loop,
)
from fmpy import read_model_description

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)
from stewart_fmu.native import build
from stewart_fmu.native.avx_copy import HEADER as AVX_HEADER
from stewart_fmu.native.avx_copy import avx_copy_name
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS
from stewart_fmu.studies.robustness import CASES
from stewart_fmu.trajectories import TRAJECTORIES

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="the native FMUs need gcc")
FORCES = [f"controller.{name}" for name in FORCE_NAMES]
STEP = 0.01  # s
FMI2_WARNING = 1


def _compared(frame: pd.DataFrame) -> list[str]:
    """The recorded columns of the plant and the signals (m, rad, m/s, rad/s): not the forces, nor wall times."""
    return [
        c
        for c in frame.columns
        if c.split(".")[0] != "controller" and c.split(".")[-1] not in FORCE_NAMES and c not in WALL_TIME_COLUMNS
    ]


def _assert_same_loop(native: pd.DataFrame, python: pd.DataFrame, transient: float = 1e-8) -> None:
    """The same algorithm in C: only rounding may differ (1e-8 N, 1e-9 m; ``transient``: N, at the worst step)."""
    assert list(native.columns) == list(python.columns) and len(native) == len(python) > 50
    apart = np.abs(native[FORCES].to_numpy() - python[FORCES].to_numpy()).max(axis=1)
    assert apart.max() < transient and apart[len(apart) // 2 :].max() < 1e-9  # N
    columns = _compared(python)
    assert np.abs(native[columns].to_numpy() - python[columns].to_numpy()).max() < transient / 10  # m, rad, m/s
    same = ["controller.status", "controller.loop_delay", "controller.loop_delay_found", "controller.reference_lead"]
    assert (native[same].to_numpy() == python[same].to_numpy()).all()


@pytest.mark.parametrize(
    ("trajectory", "algorithm"),
    [*((name, "gauss-seidel") for name in TRAJECTORIES), ("eight_osc", "jacobi")],
)
def test_the_all_native_nmpc_loop_gives_the_python_loops_numbers(
    tmp_path: Path, fmu_dir: Path, trajectory: str, algorithm: str
) -> None:
    # Trajectory, NMPC and plant all native (FMI 2.0) against all PythonFMU, 20 s of each reference.
    folder = reference_scenario(tmp_path, trajectory, "nmpc", fmu_dir)
    python, native = (run_loop(folder, native, 20.0, algorithm) for native in (False, True))
    assert len(native) == 2001
    _assert_same_loop(native, python)
    reference = np.array([TRAJECTORIES[trajectory].evaluate(t)[0][0, :3] for t in native["time"].to_numpy()[100:]])
    error = native[[f"platform.{n}" for n in POSE_NAMES[:3]]].to_numpy()[100:] - reference
    assert np.sqrt(np.mean(np.sum(error**2, axis=1))) < 5e-5  # m: it tracks (about 10 um)


@pytest.mark.parametrize("case", list(CASES))
def test_the_all_native_nmpc_robustness_cases_give_the_python_loops_numbers(
    tmp_path: Path, fmu_dir: Path, case: str
) -> None:
    # Each robustness case of the NMPC on trajectory IV (payload, push, noise, legs only, Jacobi
    # order, delay ...), every component on its twin (Disturbance and Sensors too), 20 s.
    folder = robustness_scenario(tmp_path, f"eight_osc_{case}_nmpc", fmu_dir)
    python, native = (run_loop(folder, native, 20.0, CASES[case].algorithm) for native in (False, True))
    # Combined (a heavier plant, encoder noise, Jacobi order): while the delay search switches in
    # the first second, the loop amplifies rounding (2e-11 N at 0.05 s, then 1.8e-7 N at 0.55 s
    # after the switch at 0.43 s, 7.3e-7 N since the first step's mixing went undamped: the same
    # 1e-11 seed, amplified differently), then 1e-11 N again from 2 s on.
    _assert_same_loop(native, python, 1e-6 if case == "combined" else 1e-8)


def test_the_fmi3_nmpc_closes_the_loop_as_the_fmi2_one(tmp_path: Path, fmu_dir: Path) -> None:
    folder = reference_scenario(tmp_path, "circle_osc", "nmpc", fmu_dir)
    runs = []
    for suffix in ("Native", "Native3"):
        scenario = load_scenario(folder)
        for component in scenario.components:
            component.source = component.source.with_name(f"{component.source.stem}{suffix}.fmu")
        runs.append(Master(scenario, progress=False).run(3.0))
    columns = [c for c in runs[0].columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(runs[1][columns].to_numpy() - runs[0][columns].to_numpy()).max() < 1e-12


# -- one FMU stepped by hand -----------------------------------------------------------------------
def _reference(k: int) -> dict[str, float]:
    """Trajectory II's reference for the step from sample k (its next sample's, as Gauss-Seidel order gives it)."""
    pose, rate, _ = TRAJECTORIES["circle_osc"].evaluate((k + 1) * STEP)
    return dict(zip(REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES, np.concatenate([pose[0], rate[0]]), strict=True))


def _measured(plant: FmuHost) -> dict[str, float]:
    """The NMPC's measured inputs: the plant's pose and rates."""
    return dict(zip(POSE_NAMES + RATE_NAMES, plant.get(*POSE_NAMES, *RATE_NAMES), strict=True))


def _loop(nmpc: FmuHost, plant: FmuHost, steps: range) -> np.ndarray:
    """The NMPC and the native plant in Gauss-Seidel order over ``steps``: the forces of each (N)."""
    forces = []
    for k in steps:
        nmpc.set(**_reference(k), **_measured(plant))
        nmpc.slave.doStep(k * STEP, STEP)
        forces.append(nmpc.get(*FORCE_NAMES))
        plant.set(**dict(zip(FORCE_NAMES, forces[-1], strict=True)))
        plant.slave.doStep(k * STEP, STEP)
    return np.array(forces)


def _hosts(fmu_dir: Path, name: str, **settings: float) -> tuple[FmuHost, FmuHost]:
    nmpc = FmuHost(fmu_dir / f"{name}.fmu", f"nmpc_{name}")
    plant = FmuHost(fmu_dir / "StewartPlatformNative.fmu", f"plant_for_{name}")
    plant.initialize()
    nmpc.enter_initialization(**settings)
    nmpc.set(**_reference(-1), **_measured(plant))
    nmpc.slave.exitInitializationMode()
    return nmpc, plant


def test_a_state_set_again_replays_the_run_and_a_serialized_one_moves_to_another_instance(fmu_dir: Path) -> None:
    nmpc, plant = _hosts(fmu_dir, "NMPCNative")
    other, other_plant = _hosts(fmu_dir, "NMPCNative", Q_x=1.0)  # other settings: the state brings its own
    python, _ = _hosts(fmu_dir, "NMPC")
    try:
        _loop(nmpc, plant, range(20))
        saved, saved_plant = nmpc.slave.getFMUstate(), plant.slave.getFMUstate()
        first = _loop(nmpc, plant, range(20, 40))
        nmpc.slave.setFMUstate(saved)
        plant.slave.setFMUstate(saved_plant)
        assert np.array_equal(_loop(nmpc, plant, range(20, 40)), first)
        bytes_ = nmpc.slave.serializeFMUstate(saved)
        other.slave.setFMUstate(other.slave.deSerializeFMUstate(bytes_))
        other_plant.slave.setFMUstate(saved_plant)
        assert np.array_equal(_loop(other, other_plant, range(20, 40)), first)
        foreign = python.slave.serializeFMUstate(python.slave.getFMUstate())
        expect_fmi2_error(nmpc, lambda: nmpc.slave.deSerializeFMUstate(foreign), "not a state saved by NMPCNative")
        broken = bytes(bytes_[: len(bytes_) - 8])  # the controller's part cut short
        expect_fmi2_error(nmpc, lambda: nmpc.slave.setFMUstate(nmpc.slave.deSerializeFMUstate(broken)), "not a state")
        assert np.isfinite(_loop(nmpc, plant, range(40, 42))).all()  # still usable
        nmpc.slave.freeFMUstate(saved)
    finally:
        for host in (nmpc, plant, other, other_plant, python):
            host.close()


def test_a_reset_instance_starts_again_as_a_new_one(fmu_dir: Path) -> None:
    nmpc, plant = _hosts(fmu_dir, "NMPCNative", horizon=10)
    try:
        first = _loop(nmpc, plant, range(30))
        for host in (nmpc, plant):
            host.slave.reset()
        plant.initialize()
        nmpc.enter_initialization(horizon=10)
        nmpc.set(**_reference(-1), **_measured(plant))
        nmpc.slave.exitInitializationMode()
        assert np.array_equal(_loop(nmpc, plant, range(30)), first)
    finally:
        nmpc.close()
        plant.close()


@pytest.mark.parametrize(
    "settings",
    [
        {"x_max": 0.03, "T_pose": 1e7},  # the soft workspace bound active (the full QP)
        {"dF_max": 2.0, "F_min": -15.0, "S_3": 0.05, "R_4": 1.0},  # the hard bounds and other weights
        {"offset_free": False, "bias_correction": True},  # the paper's bias instead of the filter
        {"terminal_cost": False, "horizon": 8, "relinearise": 8},
        {"noise_position": 1e-5, "noise_velocity": 1e-4, "process_noise_velocity": 1e-3, "input_delay": 0},
    ],
)
def test_other_settings_steer_as_the_python_nmpcs(fmu_dir: Path, settings: dict) -> None:
    # The declaration's numbers resolved in C from the variables: the same problem as Python's.
    runs, warnings = [], []
    for name in ("NMPCNative", "NMPC"):
        nmpc, plant = _hosts(fmu_dir, name, **settings)
        try:
            runs.append(_loop(nmpc, plant, range(150)))
        finally:
            warnings.append([text for status, text in nmpc.messages if status == FMI2_WARNING])
            nmpc.close()
            plant.close()
    assert np.abs(runs[0] - runs[1]).max() < 1e-8
    assert np.abs(runs[0]).max() > 1.0  # N: it steered
    assert warnings[0] == warnings[1]


def test_settings_changed_within_a_run_steer_as_the_python_nmpcs(fmu_dir: Path) -> None:
    # Tunable settings and model parameters: a new weight, a new input delay (every interval
    # relinearised), a new model mass and a new horizon (a cold start), each after a while.
    runs = []
    for name in ("NMPCNative", "NMPC"):
        nmpc, plant = _hosts(fmu_dir, name)
        try:
            forces = [_loop(nmpc, plant, range(30))]
            changes = ({"Q_x": 1e4}, {"input_delay": 0}, {"m_platform": 1.6}, {"horizon": 12})
            for start, change in zip(range(30, 150, 30), changes, strict=True):
                nmpc.set(**change)
                forces.append(_loop(nmpc, plant, range(start, start + 30)))
            runs.append(np.concatenate(forces))
        finally:
            nmpc.close()
            plant.close()
    assert np.abs(runs[0] - runs[1]).max() < 1e-8


def _error_of(fmu: Path, at_initialization: dict, at_step: dict | None, step: float = STEP) -> str:
    """What the NMPC FMU logs when initialized with ``at_initialization`` (and stepped after setting ``at_step``)."""
    host = FmuHost(fmu, f"bad_{fmu.stem}")
    try:
        if at_step is None:
            host.enter_initialization(**at_initialization)
            return expect_fmi2_error(host, host.slave.exitInitializationMode)
        host.initialize(**at_initialization)
        home_legs = dict(zip(LEG_NAMES, StewartPlatformModel().leg_lengths(HOME_POSE), strict=True))
        host.set(**_reference(0), **home_legs)
        host.set(**at_step)
        message = expect_fmi2_error(host, lambda: host.slave.doStep(0.0, step))
        starts = {v.name: float(v.start) for v in read_model_description(str(fmu)).modelVariables if v.name in at_step}
        host.set(**{**starts, **home_legs, **_reference(0)})
        host.slave.doStep(0.0, STEP)  # still usable
        assert np.isfinite(host.get(*FORCE_NAMES)).all()
        return message
    finally:
        host.close()


@pytest.mark.parametrize(
    ("at_initialization", "at_step", "step"),
    [
        ({"horizon": 300}, None, STEP),
        ({"R_2": 0.0}, None, STEP),  # (its lower bound is open)
        ({"F_min": 0.0, "F_max": 0.0}, None, STEP),
        ({"yaw_min": 0.6}, None, STEP),
        ({"process_noise_velocity": float("nan")}, None, STEP),
        ({"m_platform": -1.0}, None, STEP),
        ({"L_max": 0.3}, None, STEP),
        ({"I_platform_zz": 1.0}, None, STEP),
        ({}, {"y_ref": float("nan")}, STEP),
        ({}, {"dpitch": float("inf")}, STEP),
        ({}, {"z_ref": 1.2}, STEP),  # unreachable
        ({}, {"vx_ref": 50.0}, STEP),
        ({}, {}, 0.02),  # not the sample time
        ({"legs_only": True}, {"L3": float("nan")}, STEP),
    ],
)
def test_bad_input_is_refused_with_the_python_nmpcs_message_and_the_instance_stays_usable(
    fmu_dir: Path, at_initialization: dict, at_step: dict | None, step: float
) -> None:
    native = _error_of(fmu_dir / "NMPCNative.fmu", at_initialization, at_step, step)
    python = _error_of(fmu_dir / "NMPC.fmu", at_initialization, at_step, step)
    assert native == python and native, (native, python)


def test_the_fmi3_nmpc_refuses_a_bad_setting_and_takes_a_good_one(fmu_dir: Path) -> None:
    host = Fmi3Host(fmu_dir / "NMPCNative3.fmu", "nmpc3")
    try:
        host.enter_initialization(horizon=1)
        with pytest.raises(Exception):  # noqa: B017, PT011 - fmpy raises its own exception type
            host.slave.exitInitializationMode()
        assert any("horizon = 1 is out of range" in message for message in host.errors())
        host.set(horizon=10)
        host.slave.exitInitializationMode()
        host.set(**_reference(0))
        host.slave.doStep(0.0, STEP)
        assert np.isfinite(host.get(*FORCE_NAMES)).all()
    finally:
        host.close()


def test_the_fmi3_nmpc_built_from_its_sources_alone_steers_as_the_shipped_binary(tmp_path: Path, fmu_dir: Path) -> None:
    # fmpy builds it with cmake from sources/ (its own C, the generated model, DAQP's C) at -O0.
    folder = built_from_sources(fmu_dir / "NMPCNative3.fmu", tmp_path)
    rebuilt = tmp_path / "rebuilt" / "NMPCNative3.fmu"
    rebuilt.parent.mkdir()
    with zipfile.ZipFile(rebuilt, "w") as archive:
        for path in sorted(folder.rglob("*")):
            archive.write(path, path.relative_to(folder).as_posix())
    runs = []
    for source in (fmu_dir / "NMPCNative3.fmu", rebuilt):
        scenario = load_scenario(reference_scenario(tmp_path / source.parent.name, "circle_osc", "nmpc", fmu_dir))
        next(c for c in scenario.components if c.name == "controller").source = source
        runs.append(Master(scenario, progress=False).run(1.0))
    assert np.abs(runs[1][FORCES].to_numpy() - runs[0][FORCES].to_numpy()).max() < 1e-12


def test_every_native_fmu_carries_the_avx_copy_that_its_c_calls(fmu_dir: Path) -> None:
    carriers = []
    for variant in build.VARIANTS.values():
        with zipfile.ZipFile(fmu_dir / f"{variant.model_identifier}.fmu") as archive:
            names = [name for name in archive.namelist() if name.startswith("sources/") and name.endswith(".c")]
            texts = {name.removeprefix("sources/"): archive.read(name).decode() for name in names}
        copy = avx_copy_name(Path(f"{variant.generated}.c"))
        callers = [name for name, text in texts.items() if name != copy and f'#include "{AVX_HEADER}"' in text]
        assert (copy in texts) == bool(callers), (variant.model_identifier, callers)  # (else it fails to link)
        carriers += [variant.model_identifier] if callers else []
    assert sorted(carriers) == ["NMPCNative", "NMPCNative3"]  # the real-time iteration's C calls it
