"""Scenarios and the master algorithm: end-to-end runs through the built FMUs, against in-process loops."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import expect_fmi2_error, nmpc_closed_loop

from stewart_fmu.cli import main
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.pid import Pid, PidSettings
from stewart_fmu.controllers import PID_SCENARIO_KD
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.metrics import compute_metrics
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario
from stewart_fmu.model.plant import Plant
from stewart_fmu.names import FORCE_NAMES, POSE_NAMES, RATE_NAMES, REFERENCE_POSE_NAMES, REFERENCE_RATE_NAMES
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS, scenario_names, scenario_xml
from stewart_fmu.studies.robustness import robustness_names, robustness_xml
from stewart_fmu.trajectories import get_trajectory

REPO = Path(__file__).resolve().parents[1]
H = 0.01


def _scenario(tmp_path: Path, fmu_dir: Path, name: str, edit: tuple[str, str] | None = None) -> Path:
    """A copy of scenario ``name`` whose components come from ``fmu_dir`` (optionally edited)."""
    if name in robustness_names():
        text = robustness_xml(name, fmu_folder=str(fmu_dir))
    else:
        trajectory, controller = name.rsplit("_", 1)
        text = scenario_xml(trajectory, controller, fmu_folder=str(fmu_dir))
    if edit is not None:
        assert edit[0] in text
        text = text.replace(*edit)
    folder = tmp_path / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SSD_FILE).write_text(text)
    return folder


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> dict[str, pd.DataFrame]:
    """circle_osc with each controller for 3 s through the built FMUs and the master (Gauss-Seidel)."""
    folder = tmp_path_factory.mktemp("scenarios")
    return {
        controller: Master(load_scenario(_scenario(folder, fmu_dir, f"circle_osc_{controller}")), progress=False).run(
            3.0
        )
        for controller in ("nmpc", "pid")
    }


def test_committed_scenarios_are_what_the_generator_writes() -> None:
    for name in scenario_names():
        trajectory, controller = name.rsplit("_", 1)
        assert (REPO / "scenarios" / name / SSD_FILE).read_text() == scenario_xml(trajectory, controller), name
        scenario = load_scenario(REPO / "scenarios" / name)
        assert (scenario.start_time, scenario.stop_time, scenario.step_size) == (0.0, 20.0, 0.01)


def test_nmpc_run_keeps_bounds_and_tracks_after_the_transient(short_runs: dict[str, pd.DataFrame]) -> None:
    frame = short_runs["nmpc"]
    assert len(frame) == 301 and np.allclose(frame["time"], np.arange(301) * H, rtol=0, atol=1e-12)
    forces = frame[[f"platform.{name}" for name in FORCE_NAMES]].to_numpy()
    assert np.abs(forces).max() <= 20.0
    assert np.all(frame["controller.status"] == 0)
    metrics = compute_metrics(frame)
    assert metrics["max_position_error_after_1s_m"] < 1e-4  # measured 2.1e-5 m
    assert metrics["settling_time_s"] < 0.6  # measured 0.37 s (the paper: about 0.4 s)
    assert metrics["solve_time_median_s"] > 0


def test_nmpc_tracks_better_than_pid_on_the_same_run(short_runs: dict[str, pd.DataFrame]) -> None:
    nmpc, pid = (compute_metrics(short_runs[c]) for c in ("nmpc", "pid"))
    assert nmpc["rms_position_error_after_1s_m"] < 0.01 * pid["rms_position_error_after_1s_m"]
    assert nmpc["rms_orientation_error_rad"] < pid["rms_orientation_error_rad"]


def test_master_equals_an_in_process_loop_of_the_same_cores(short_runs: dict[str, pd.DataFrame]) -> None:
    frame = short_runs["pid"]
    plant, pid, trajectory = Plant(), Pid(PidSettings(kd=PID_SCENARIO_KD)), get_trajectory("circle_osc")
    poses = [plant.pose]
    for k in range(300):
        reference, _, _ = trajectory.evaluate((k + 1) * H)  # Gauss-Seidel: the trajectory steps first
        plant.step(pid.step(reference[0], plant.leg_lengths, plant.leg_rates, H), H)
        poses.append(plant.pose)
    master = frame[[f"platform.{name}" for name in POSE_NAMES]].to_numpy()
    # The FMU runs the compiled plant step, the loop CasADi's virtual machine: 1e-13 apart per step.
    assert np.abs(master - np.array(poses)).max() < 1e-9


def test_master_forces_are_those_of_a_core_loop_prepared_or_not(
    short_runs: dict[str, pd.DataFrame], nmpc_functions: NmpcFunctions
) -> None:
    # The master sets the initial inputs in initialization mode, and the NMPC FMU prepares its
    # first step from them: one QP from the plan prepared for Gauss-Seidel order, a hair's breadth
    # from the cold step's converged forces (before, one Gauss-Newton step cold, two prepared: 1.1 N).
    master = short_runs["nmpc"][[f"controller.{name}" for name in FORCE_NAMES]].to_numpy()[1:]
    for prepared, tolerance in ((True, 1e-6), (False, 0.05)):  # (compiled against uncompiled plant step)
        loop = nmpc_closed_loop(Nmpc(functions=nmpc_functions), "circle_osc", 20, prepare=prepared)["forces"]
        assert np.abs(master[:20] - loop).max() < tolerance  # N


def test_a_host_that_sets_no_initial_inputs_gets_the_masters_results(tmp_path: Path, fmu_dir: Path) -> None:
    # A plain loop over the FMUs that sets inputs only after leaving initialization mode (as the
    # FMU Manipulation Toolbox's container does): the NMPC's first step starts cold there and
    # converges. It used to start at F1 = -20 N instead of -17.57 N, its poses up to 1.44 mm from
    # the master's; the master's own first step, iterated to convergence too, gives its forces.
    steps = 100
    scenario = load_scenario(_scenario(tmp_path, fmu_dir, "circle_nmpc"))
    scenario.component("controller").bind("first_step_qps", 0)  # (by default it runs one QP: 5e-3 N off)
    master = Master(scenario, progress=False).run(steps * H)
    hosts = {
        name: FmuHost(fmu_dir / f"{fmu}.fmu", name)
        for name, fmu in (("trajectory", "Trajectory"), ("controller", "NMPC"), ("platform", "StewartPlatform"))
    }
    try:
        hosts["trajectory"].initialize(trajectory="circle")
        hosts["controller"].initialize()
        hosts["platform"].initialize()
        references = [*REFERENCE_POSE_NAMES, *REFERENCE_RATE_NAMES]
        measured = [*POSE_NAMES, *RATE_NAMES]
        forces, poses = [], []
        for k in range(steps):  # Gauss-Seidel: trajectory, controller, plant
            hosts["trajectory"].slave.doStep(k * H, H)
            hosts["controller"].set(**dict(zip(references, hosts["trajectory"].get(*references), strict=True)))
            hosts["controller"].set(**dict(zip(measured, hosts["platform"].get(*measured), strict=True)))
            hosts["controller"].slave.doStep(k * H, H)
            forces.append(hosts["controller"].get(*FORCE_NAMES))
            hosts["platform"].set(**dict(zip(FORCE_NAMES, forces[-1], strict=True)))
            hosts["platform"].slave.doStep(k * H, H)
            poses.append(hosts["platform"].get(*POSE_NAMES))
    finally:
        for host in hosts.values():
            host.close()
    expected_forces = master[[f"controller.{name}" for name in FORCE_NAMES]].to_numpy()[1:]
    expected_poses = master[[f"platform.{name}" for name in POSE_NAMES]].to_numpy()[1:]
    assert np.abs(np.array(forces) - expected_forces).max() < 1e-6  # N
    assert np.abs(np.array(poses) - expected_poses).max() < 1e-6  # m, rad


def test_jacobi_order_delays_the_loop_by_one_step(tmp_path: Path, fmu_dir: Path) -> None:

    scenario = load_scenario(_scenario(tmp_path, fmu_dir, "circle_nmpc"))
    seidel = Master(scenario, "gauss-seidel", progress=False).run(0.3)
    jacobi = Master(scenario, "jacobi", progress=False).run(0.3)
    forces = [f"controller.{name}" for name in FORCE_NAMES]
    inputs = [f"platform.{name}" for name in FORCE_NAMES]
    # Jacobi: the plant's forces over a step are the controller's outputs of the step before.
    assert np.allclose(jacobi[inputs].to_numpy()[1:], jacobi[forces].to_numpy()[:-1], rtol=0, atol=1e-12)
    assert np.allclose(seidel[inputs].to_numpy(), seidel[forces].to_numpy(), rtol=0, atol=1e-12)
    assert not np.allclose(seidel["platform.x"], jacobi["platform.x"])


def test_cli_run_writes_results_metrics_and_plots(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    folder = _scenario(tmp_path, fmu_dir, "eight_pid")
    out = tmp_path / "out"
    assert main(["run", str(folder), "--out", str(out), "--stop-time", "1.5", "--no-progress"]) == 0
    frame = pd.read_csv(out / "results.csv")
    assert len(frame) == 151 and frame.columns[0] == "time"
    assert {"trajectory.x_ref", "controller.F1", "platform.x", "platform.F1", "platform.L6"} <= set(frame.columns)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("rms_position_error_m", "rms_position_error_after_1s_m", "max_position_error_after_1s_m"):
        assert metrics[key] > 0
    assert metrics["max_abs_force_N"] > 0
    for png in ("tracking.png", "path_3d.png", "errors.png", "forces.png"):
        assert (out / png).stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("name", "edit", "words"),
    [
        ("circle_pid", ("<ssd:Elements>", "<ssd:Elements"), "not well-formed XML"),
        ("circle_pid", ("ssd:Connections", "ssd:Wires"), "not a valid SSP 1.0"),
        ("circle_pid", ("PID.fmu", "PIDX.fmu"), "FMU not found"),
        ("circle_pid", ('value="circle"', 'value="square"'), "trajectory = 'square' is unknown; allowed: circle"),
        ("circle_nmpc", ('"F6"', '"F7"'), "has no variable 'F7'"),
        ("circle_nmpc", ('stopTime="20"', 'stopTime="-1"'), "stopTime > startTime"),
    ],
)
def test_broken_scenarios_fail_with_one_clear_line(
    tmp_path: Path, fmu_dir: Path, capsys, name: str, edit: tuple[str, str], words: str
) -> None:
    folder = _scenario(tmp_path, fmu_dir, name, edit)
    assert main(["run", str(folder), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("error: ") and words in error[0], error


def test_missing_scenario_folder_fails_with_one_clear_line(tmp_path: Path, capsys) -> None:
    assert main(["run", str(tmp_path / "nothing"), "--no-progress"]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "SystemStructure.ssd: not found" in error[0]


# The NMPC finds Jacobi order's delay; told a wrong one, its loop is badly tuned and amplifies
# the engines' last-digit differences (2.4e-9 after 1 s instead of 1e-11).
@pytest.mark.parametrize(("name", "seconds"), [("circle_osc_pid", 3.0), ("eight_jacobi_nmpc", 1.0)])
def test_libcosim_agrees_with_the_master_in_jacobi_order(
    tmp_path: Path, fmu_dir: Path, name: str, seconds: float
) -> None:
    from stewart_fmu.cosim.libcosim_engine import run_libcosim

    folder = _scenario(tmp_path, fmu_dir, name)
    ours = Master(load_scenario(folder), "jacobi", progress=False).run(seconds).iloc[1:].reset_index(drop=True)
    theirs = run_libcosim(load_scenario(folder), seconds, progress=False)
    assert list(theirs.columns) == list(ours.columns) and len(theirs) == round(seconds / H)
    compared = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(theirs[compared].to_numpy() - ours[compared].to_numpy()).max() < 1e-9
    assert np.ptp(ours["platform.x"]) > 0.01  # the platform moved


@pytest.mark.parametrize(("name", "seconds"), [("circle_osc_pid", 2.0), ("circle_osc_jacobi_nmpc", 1.0)])
def test_ecos_agrees_with_the_master_in_jacobi_order(tmp_path: Path, fmu_dir: Path, name: str, seconds: float) -> None:
    # The unchanged scenario folder in ecos (ecospy; its library needs libtbb.so.12, which .ci/run installs).
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as error:
        pytest.skip(f"ecos is not available here: {error}")
    from stewart_fmu.cosim.ecos_engine import run_ecos

    folder = _scenario(tmp_path, fmu_dir, name)
    ours = Master(load_scenario(folder), "jacobi", progress=False).run(seconds).iloc[1:].reset_index(drop=True)
    theirs = run_ecos(load_scenario(folder), seconds, progress=False)
    assert list(theirs.columns) == list(ours.columns) and len(theirs) == round(seconds / H)
    compared = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(theirs[compared].to_numpy() - ours[compared].to_numpy()).max() < 1e-9  # measured 1.4e-12
    assert np.ptp(ours["platform.x"]) > 0.01


@pytest.mark.parametrize(("name", "seconds"), [("eight_osc_pid", 2.0), ("circle_nmpc", 0.5)])
def test_scenario_as_one_fmu_runs_in_plain_fmpy_and_equals_the_master(
    tmp_path: Path, fmu_dir: Path, name: str, seconds: float
) -> None:
    import subprocess
    import sys

    folder = _scenario(tmp_path, fmu_dir, name)
    container = tmp_path / f"{name}.fmu"
    assert main(["export-fmu", str(folder), "--out", str(container)]) == 0
    output = tmp_path / "container.csv"
    fmpy = [sys.executable, "-m", "fmpy.cli"]  # the `fmpy` command
    subprocess.run(
        [
            *fmpy,
            "simulate",
            str(container),
            "--stop-time",
            str(seconds),
            "--output-interval",
            "0.01",
            "--output-file",
            str(output),
        ],
        check=True,
        cwd=tmp_path,
    )
    theirs = pd.read_csv(output)
    ours = Master(load_scenario(folder), "jacobi", progress=False).run(seconds)
    columns = [c for c in theirs.columns if c not in ("time", *WALL_TIME_COLUMNS)]
    assert len(theirs) == len(ours) == round(seconds / H) + 1
    # (two processes: the NMPC's numbers differed by up to 4.2e-12 there with the cores under load;
    # the other engines' cross-checks hold the same 1e-10)
    assert np.abs(theirs[columns].to_numpy() - ours[columns].to_numpy()).max() < 1e-10


def test_every_fmu_and_container_claims_only_platforms_it_has_binaries_for(tmp_path: Path, fmu_dir: Path) -> None:
    import zipfile

    from fmpy import supported_platforms

    fmi3_names = {"x86_64-linux": "linux64", "x86_64-windows": "win64", "x86_64-darwin": "darwin64"}

    def folders(fmu: Path) -> set[str]:  # binaries/<platform>/<file>, in fmpy's names for FMI 2.0's platforms
        with zipfile.ZipFile(fmu) as archive:
            names = [n.split("/") for n in archive.namelist() if n.startswith("binaries/")]
        return {fmi3_names.get(parts[1], parts[1]) for parts in names if len(parts) > 2 and parts[2]}

    inner = {}
    for fmu in fmu_dir.glob("*.fmu"):
        claimed = set(supported_platforms(str(fmu))) - {"c-code"}
        assert claimed and claimed == {p for p in folders(fmu) if p != "c-code"}, fmu.name  # each with its library
        inner[fmu.stem] = claimed
    folder = _scenario(tmp_path, fmu_dir, "circle_pid")
    container = tmp_path / "circle_pid.fmu"
    assert main(["export-fmu", str(folder), "--out", str(container)]) == 0
    shared = inner["Trajectory"] & inner["PID"] & inner["StewartPlatform"]
    assert set(supported_platforms(str(container))) == folders(container) == shared
    assert "darwin64" not in shared  # (no inner FMU has a macOS binary)


def test_two_plants_with_different_masses_in_one_run_stay_independent(tmp_path: Path, fmu_dir: Path) -> None:
    from stewart_fmu.studies.catalogue import LoopSpec, system_xml

    def write(name: str, loops: list[LoopSpec]) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        (folder / SSD_FILE).write_text(system_xml(name, loops, fmu_folder=str(fmu_dir)))
        return folder

    heavy = {"platform": {"m_platform": 3.0}, "controller": {}}
    both = write("two_plants", [LoopSpec("circle", "pid", "a_"), LoopSpec("circle", "pid", "b_", heavy)])
    together = Master(load_scenario(both), progress=False).run(1.0)
    alone = {
        "a_": Master(load_scenario(write("light", [LoopSpec("circle", "pid")])), progress=False).run(1.0),
        "b_": Master(load_scenario(write("heavy", [LoopSpec("circle", "pid", "", heavy)])), progress=False).run(1.0),
    }
    for prefix, frame in alone.items():
        for name in POSE_NAMES:
            assert np.array_equal(together[f"{prefix}platform.{name}"], frame[f"platform.{name}"]), (prefix, name)
    assert np.abs(together["a_platform.z"] - together["b_platform.z"]).max() > 1e-3  # the masses tell


def test_a_component_runs_with_another_fmu_without_editing_the_ssd(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    folder = _scenario(tmp_path, fmu_dir, "circle_pid")
    other = tmp_path / "elsewhere" / "Plant.fmu"
    other.parent.mkdir()
    shutil.copy(fmu_dir / "StewartPlatform.fmu", other)
    runs = {}
    for label, extra in (("ssd", []), ("swapped", ["--fmu", f"platform={other}"])):
        out = tmp_path / label
        assert main(["run", str(folder), "--stop-time", "0.5", "--no-progress", "--out", str(out), *extra]) == 0
        runs[label] = pd.read_csv(out / "results.csv")
    pd.testing.assert_frame_equal(runs["ssd"], runs["swapped"])
    assert main(["run", str(folder), "--stop-time", "0.1", "--out", str(tmp_path / "x"), "--fmu", "plant=x.fmu"]) == 1
    assert "has no component 'plant'" in capsys.readouterr().err


def test_trajectory_is_selectable_by_number_in_hosts_without_string_parameters(fmu_dir: Path) -> None:
    outputs = {}
    for label, parameters in (("by name", {"trajectory": "eight"}), ("by number", {"trajectory_number": 3})):
        host = FmuHost(fmu_dir / "Trajectory.fmu", f"trajectory {label}")
        try:
            host.initialize(**parameters)
            host.slave.doStep(0.0, 0.37)
            outputs[label] = host.get("x_ref", "y_ref", "z_ref", "vx_ref")
        finally:
            host.close()
    assert outputs["by name"] == outputs["by number"] and outputs["by name"] != [0.0, 0.0, 0.5, 0.0]
    host = FmuHost(fmu_dir / "Trajectory.fmu", "trajectory 9")
    try:
        host.enter_initialization(trajectory_number=9)
        expect_fmi2_error(
            host, host.slave.exitInitializationMode, "trajectory_number = 9 is out of range; allowed range [0, 4]"
        )
    finally:
        host.close()
