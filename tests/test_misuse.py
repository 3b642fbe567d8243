"""Misuse, as a hostile user or a careless host would: FMI error semantics with logging on and off,
bad calls and state bytes, fixed parameters, huge steps, bad bindings, failed and interrupted runs.

Each test drives the real hosts (fmpy, libcosim in a child process) or the real command line.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import expect_fmi2_error

from stewart_fmu.cli import main
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.results_folder import LOCK_FILE
from stewart_fmu.cosim.ssp import SSD_FILE
from stewart_fmu.names import FORCE_NAMES
from stewart_fmu.studies.catalogue import scenario_xml

REPO = Path(__file__).resolve().parents[1]


def _strict_json(path: Path) -> dict:
    """JSON as a strict parser reads it (NaN and Infinity refused)."""

    def refuse(token: str) -> None:
        raise ValueError(f"{path}: {token} is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def _references(host: FmuHost, *names: str) -> list[int]:
    return [host.variables[name].valueReference for name in names]


@pytest.mark.parametrize("logging_on", [True, False], ids=["logging-on", "logging-off"])
def test_errors_are_fmi2_error_with_their_message_whether_logging_is_on_or_off(fmu_dir: Path, logging_on: bool) -> None:
    # The status comes from the call: with logging off the shim used to see no message and return OK.
    plant = FmuHost(fmu_dir / "StewartPlatform.fmu", "plant_bad_mass", logging_on=logging_on)
    try:
        plant.enter_initialization(m_platform=-1.0)
        expect_fmi2_error(plant, plant.slave.exitInitializationMode, "m_platform = -1 kg is out of range")
    finally:
        plant.close()
    plant = FmuHost(fmu_dir / "StewartPlatform.fmu", "plant_nan", logging_on=logging_on)
    try:
        plant.initialize()
        plant.set(F1=float("nan"))
        expect_fmi2_error(plant, lambda: plant.slave.doStep(0.0, 0.01), "F1 = nan is not finite")
        plant.set(F1=3.866)
        expect_fmi2_error(plant, lambda: plant.slave.doStep(0.0, -0.01), "step size = -0.01 s is out of range")
        plant.slave.doStep(0.0, 0.01)  # and it goes on
    finally:
        plant.close()
    trajectory = FmuHost(fmu_dir / "Trajectory.fmu", "square", logging_on=logging_on)
    try:
        trajectory.enter_initialization(trajectory="square")
        expect_fmi2_error(trajectory, trajectory.slave.exitInitializationMode, "'square' is unknown")
    finally:
        trajectory.close()


@pytest.mark.parametrize("logging_on", [True, False], ids=["logging-on", "logging-off"])
def test_bad_calls_are_fmi2_error_and_the_instance_stays_usable(fmu_dir: Path, logging_on: bool) -> None:
    host = FmuHost(fmu_dir / "StewartPlatform.fmu", "bad_calls", logging_on=logging_on)
    slave = host.slave
    try:
        host.initialize()
        host.set(**dict.fromkeys(FORCE_NAMES, 3.866))
        x, stroke, x0 = _references(host, "x", "stroke_limit_is_error", "x0")
        expect_fmi2_error(host, lambda: slave.getReal([99999]), "value reference 99999 is unknown")
        expect_fmi2_error(host, lambda: slave.getString([x]), "x (value reference", "is a Real, not a String")
        expect_fmi2_error(host, lambda: slave.getInteger([x]), "not a Integer")
        expect_fmi2_error(host, lambda: slave.setReal([stroke], [1.0]), "is a Boolean, not a Real")
        expect_fmi2_error(host, lambda: slave.setBoolean([x], [True]), "is a Real, not a Boolean")
        expect_fmi2_error(host, lambda: slave.setReal([x], [0.1]), "x is an output")
        # FMI 2.0 allows fixed parameters only until initialization ends; it used to be accepted and ignored.
        expect_fmi2_error(host, lambda: slave.setReal([x0], [0.1]), "x0 is a fixed parameter")
        assert slave.getReal([x0]) == [0.0]
        # A huge step used to integrate for ever.
        expect_fmi2_error(host, lambda: slave.doStep(0.0, 1e300), "at most 1 s")
        good = slave.serializeFMUstate(slave.getFMUstate())
        for junk in (
            b"",
            b"garbage",
            np.random.default_rng(3).bytes(300),
            good[: len(good) // 2],
            good[:-1] + b', "big": ' + b"9" * 5000 + b"}",
            b"[" * 100_000,
        ):
            expect_fmi2_error(
                host, lambda junk=junk: slave.deSerializeFMUstate(junk), "not a state saved by StewartPlatform"
            )
        # All of that left it working: it steps, and its own state round-trips.
        slave.doStep(0.0, 0.01)
        slave.setFMUstate(slave.deSerializeFMUstate(slave.serializeFMUstate(slave.getFMUstate())))
        assert np.isfinite(slave.getReal([x])[0])
    finally:
        host.close()


def test_set_fmu_state_is_all_or_nothing_and_refuses_other_fmus_states(fmu_dir: Path) -> None:
    plant = FmuHost(fmu_dir / "StewartPlatform.fmu", "state_plant")
    trajectory = FmuHost(fmu_dir / "Trajectory.fmu", "state_trajectory")
    try:
        plant.initialize()
        trajectory.initialize(trajectory="eight")
        plant.set(**dict.fromkeys(FORCE_NAMES, 4.0))
        plant.slave.doStep(0.0, 0.01)
        saved = plant.slave.serializeFMUstate(plant.slave.getFMUstate())
        plant.slave.doStep(0.01, 0.01)
        before = plant.get("x", "z", "F1")
        # A value of the wrong type among the saved ones: refused, and nothing of it applied.
        poisoned = saved.replace(b'"F1": 4.0', b'"F1": "4"', 1)
        assert poisoned != saved
        expect_fmi2_error(plant, lambda: plant.slave.setFMUstate(plant.slave.deSerializeFMUstate(poisoned)), "F1")
        wrong_type = saved.replace(b'"stroke_limit_is_error": true', b'"stroke_limit_is_error": "yes"', 1)
        assert wrong_type != saved
        expect_fmi2_error(plant, lambda: plant.slave.setFMUstate(plant.slave.deSerializeFMUstate(wrong_type)), "stroke")
        assert plant.get("x", "z", "F1") == before
        # Another FMU's state (as an object in memory, and as bytes) is refused too.
        other = trajectory.slave.getFMUstate()
        expect_fmi2_error(plant, lambda: plant.slave.setFMUstate(other), "saved by a 'Trajectory' FMU")
        foreign = trajectory.slave.serializeFMUstate(other)
        expect_fmi2_error(
            plant, lambda: plant.slave.deSerializeFMUstate(foreign), "not a state saved by StewartPlatform"
        )
        assert plant.get("x", "z", "F1") == before
        plant.slave.setFMUstate(plant.slave.deSerializeFMUstate(saved))  # its own state still restores
        assert plant.get("F1") == [4.0]
        # A NaN the host set (refused only where it is used, by the next step) comes back as it was.
        plant.set(F1=float("nan"))
        with_nan = plant.slave.serializeFMUstate(plant.slave.getFMUstate())
        plant.set(F1=4.0)
        plant.slave.setFMUstate(plant.slave.deSerializeFMUstate(with_nan))
        assert math.isnan(plant.get("F1")[0])
        # (the state was saved at 0.01 s: the clock went back with it)
        expect_fmi2_error(plant, lambda: plant.slave.doStep(0.01, 0.01), "F1 = nan")
    finally:
        plant.close()
        trajectory.close()


# -- the command line -------------------------------------------------------------------------------
def _scenario(tmp_path: Path, fmu_dir: Path, name: str, *edits: tuple[str, str]) -> Path:
    trajectory, controller = name.rsplit("_", 1)
    text = scenario_xml(trajectory, controller, fmu_folder=str(fmu_dir))
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    folder = tmp_path / f"{name}_{len(list(tmp_path.iterdir()))}"
    folder.mkdir(parents=True)
    (folder / SSD_FILE).write_text(text)
    return folder


def _run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "stewart_fmu.cli", *args], capture_output=True, text=True, timeout=600, env=env
    )


def test_a_failed_run_keeps_its_rows_metrics_and_plots(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    # kd = 1 N s/m makes the PID unstable: a leg leaves the stroke before 2 s.
    folder = _scenario(tmp_path, fmu_dir, "circle_pid", ('<ssv:Real value="25.0"', '<ssv:Real value="1.0"'))
    out = tmp_path / "out"
    assert main(["run", str(folder), "--out", str(out), "--no-progress"]) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and len(error.splitlines()) == 1 and "outside the stroke" in error
    frame = pd.read_csv(out / "results.csv")
    metrics = _strict_json(out / "metrics.json")
    failure = metrics["failure"]
    assert failure["component"] == "platform" and "outside the stroke" in failure["message"]
    assert 0.1 < failure["time_s"] < 20 and frame["time"].iloc[-1] == pytest.approx(failure["time_s"])
    assert len(frame) == round(failure["time_s"] / 0.01) + 1  # every step up to the failing one
    assert metrics["rms_position_error_m"] > 0 and (out / "tracking.png").stat().st_size > 10_000
    assert not (out / "results.csv.partial").exists() and not (out / LOCK_FILE).with_suffix(".tmp").exists()


def test_short_run_metrics_are_strict_json_with_null(tmp_path: Path, fmu_dir: Path) -> None:
    folder = _scenario(tmp_path, fmu_dir, "eight_pid")
    assert main(["run", str(folder), "--out", str(tmp_path / "out"), "--stop-time", "0.5", "--no-progress"]) == 0
    metrics = _strict_json(tmp_path / "out" / "metrics.json")  # used to hold NaN
    assert metrics["rms_position_error_after_1s_m"] is None and metrics["steps"] == 50


@pytest.mark.parametrize("signal_number, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sigint_and_sigterm_stop_between_steps_and_keep_the_results(
    tmp_path: Path, fmu_dir: Path, signal_number: int, status: int
) -> None:
    folder = _scenario(tmp_path, fmu_dir, "circle_osc_nmpc")
    out, temp = tmp_path / "out", tmp_path / "temp"
    temp.mkdir()
    environment = {**os.environ, "TMPDIR": str(temp)}  # where fmpy extracts the FMUs
    # A long run (10 h of 0.01 s steps): the rows grow and stream to disk, none allocated up front.
    # The signal goes to the command's process group, as a terminal sends Ctrl-C: its figure
    # workers get it too (they leave SIGINT to the command and die of SIGTERM).
    child = subprocess.Popen(
        [sys.executable, "-m", "stewart_fmu.cli", "run", str(folder), "--out", str(out), "--stop-time", "36000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=environment,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while not (out / "results.csv.partial").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert (out / "results.csv.partial").exists(), "no rows streamed"
    os.killpg(child.pid, signal_number)
    _, error = child.communicate(timeout=120)
    assert child.returncode == status, error
    lines = [line for line in error.splitlines() if line.strip() and "step/s]" not in line]  # (not the progress)
    assert len(lines) == 1, lines  # nothing from the workers
    assert lines[-1].startswith("error: scenario interrupted by " + signal.Signals(signal_number).name), lines
    with pytest.raises(ProcessLookupError):
        os.killpg(child.pid, 0)  # no worker outlives the command
    for figure in ("tracking.png", "path_3d.png", "errors.png", "forces.png"):
        assert (out / figure).stat().st_size > 10_000  # of the rows made
    frame = pd.read_csv(out / "results.csv")
    failure = _strict_json(out / "metrics.json")["failure"]
    assert failure["signal"] == signal.Signals(signal_number).name
    assert len(frame) >= 500 and frame["time"].iloc[-1] == pytest.approx(failure["time_s"])
    assert np.all(np.isfinite(frame.to_numpy()))  # no row cut mid-line
    assert list(temp.iterdir()) == []  # the extracted FMUs are gone


def test_a_second_run_into_a_held_folder_is_refused(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    folder = _scenario(tmp_path, fmu_dir, "circle_pid")
    out = tmp_path / "out"
    out.mkdir()
    with open(out / LOCK_FILE, "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        assert main(["run", str(folder), "--out", str(out), "--stop-time", "0.1", "--no-progress"]) == 1
    assert "another run is writing into this folder" in capsys.readouterr().err
    assert not (out / "results.csv").exists()


@pytest.mark.parametrize(
    "edit, words",
    [
        (('<ssv:Real value="25.0"', '<ssv:Boolean value="true"'), ("controller.kd is a Real", "binds a Boolean")),
        (('<ssv:Real value="25.0"', '<ssv:String value="30"'), ("controller.kd is a Real", "binds a String")),
        (('<ssv:String value="circle"', '<ssv:Integer value="1"'), ("trajectory.trajectory is a String",)),
    ],
)
def test_a_binding_of_the_wrong_type_is_refused_by_every_engine(
    tmp_path: Path, fmu_dir: Path, capsys, edit: tuple, words: tuple
) -> None:
    folder = _scenario(tmp_path, fmu_dir, "circle_pid", edit)
    for arguments in (
        ["run", str(folder), "--stop-time", "0.1", "--no-progress", "--out", str(tmp_path / "a")],
        ["run", str(folder), "--engine", "libcosim", "--stop-time", "0.1", "--out", str(tmp_path / "b")],
        ["export-fmu", str(folder), "--out", str(tmp_path / "c.fmu")],
    ):
        assert main(arguments) == 1, arguments
        error = capsys.readouterr().err.strip()
        assert len(error.splitlines()) == 1 and all(word in error for word in words), error
    assert not (tmp_path / "c.fmu").exists()


def test_libcosim_run_whose_fmu_fails_to_initialize_is_one_line_not_an_abort(tmp_path: Path, fmu_dir: Path) -> None:
    # libcosim throws a C++ exception through the process (exit 134) when an FMU fails to
    # initialize: in a child process, so that an abort could not end this one.
    folder = _scenario(
        tmp_path,
        fmu_dir,
        "circle_pid",
        ('<ssd:Component name="platform"', '<ssd:Component name="platform"'),
    )
    text = (folder / SSD_FILE).read_text()
    binding = (
        '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
        'name="default"><ssv:Parameters><ssv:Parameter name="m_platform"><ssv:Real value="-1.5" /></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    start = text.index('<ssd:Component name="platform"')
    end = text.index("</ssd:Connectors>", start) + len("</ssd:Connectors>")
    connector = '<ssd:Connector name="m_platform" kind="parameter"><ssc:Real /></ssd:Connector>'
    text = text[:end] + binding + text[end:]
    text = text[:start] + text[start:end].replace("</ssd:Connectors>", connector + "</ssd:Connectors>") + text[end:]
    (folder / SSD_FILE).write_text(text)
    result = _run("run", str(folder), "--engine", "libcosim", "--stop-time", "0.1", "--out", str(tmp_path / "out"))
    assert result.returncode == 1, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "m_platform = -1.5 kg is out of range" in lines[0], lines


@pytest.mark.parametrize("value", ["inf", "nan", "-inf"])
def test_a_stop_time_that_is_not_finite_is_one_line(tmp_path: Path, fmu_dir: Path, capsys, value: str) -> None:
    folder = _scenario(tmp_path, fmu_dir, "circle_pid")
    assert main(["run", str(folder), f"--stop-time={value}", "--out", str(tmp_path / "out")]) == 1
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "stop time" in error


def test_broken_fmu_archives_are_one_line(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    text_fmu = tmp_path / "text" / "PID.fmu"
    text_fmu.parent.mkdir()
    text_fmu.write_text("not a zip archive")
    no_binaries = tmp_path / "nobin" / "PID.fmu"
    no_binaries.parent.mkdir()
    with zipfile.ZipFile(fmu_dir / "PID.fmu") as source, zipfile.ZipFile(no_binaries, "w") as target:
        for item in source.infolist():
            if not item.filename.startswith("binaries/"):
                target.writestr(item, source.read(item))
    for broken in (text_fmu, no_binaries):
        folder = _scenario(tmp_path, fmu_dir, "circle_pid", (f"{fmu_dir}/PID.fmu", str(broken)))
        assert main(["run", str(folder), "--stop-time", "0.1", "--no-progress", "--out", str(tmp_path / "o")]) == 1
        error = capsys.readouterr().err.strip()
        assert len(error.splitlines()) == 1 and str(broken) in error, error
    folder = _scenario(tmp_path, fmu_dir, "circle_pid", (f"{fmu_dir}/PID.fmu", str(text_fmu)))
    assert main(["export-fmu", str(folder), "--out", str(tmp_path / "c.fmu")]) == 1
    assert "is not a valid FMU" in capsys.readouterr().err


def test_scenario_mistakes_are_named(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    huge = _scenario(tmp_path, fmu_dir, "circle_pid", ('<ssv:Real value="25.0"', '<ssv:Real value="25.0"'))
    text = (huge / SSD_FILE).read_text().replace('name="platform"', 'name="controller"', 1)
    (huge / SSD_FILE).write_text(text)
    assert main(["run", str(huge), "--stop-time", "0.1", "--out", str(tmp_path / "o")]) == 1
    assert "component name 'controller' is used by 2 components" in capsys.readouterr().err
    nmpc = _scenario(tmp_path, fmu_dir, "circle_nmpc")
    text = (nmpc / SSD_FILE).read_text()
    start = text.index('<ssd:Component name="controller"')
    end = text.index("</ssd:Connectors>", start) + len("</ssd:Connectors>")
    binding = (
        '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
        'name="default"><ssv:Parameters><ssv:Parameter name="horizon"><ssv:Integer value="99999999999" />'
        "</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
        "</ssd:ParameterBindings>"
    )
    (nmpc / SSD_FILE).write_text(text[:end] + binding + text[end:])
    assert main(["run", str(nmpc), "--stop-time", "0.1", "--out", str(tmp_path / "o")]) == 1
    assert "99999999999 is out of range for an Integer" in capsys.readouterr().err  # it used to wrap to 1.2e9


def test_an_fmu_does_not_put_its_code_first_on_the_hosts_sys_path(fmu_dir: Path) -> None:
    # PythonFMU puts the FMU's resources (a partial copy of stewart_fmu) first on sys.path; left
    # there, every process the host spawns (a Dask worker) imported that copy and failed.
    before = [entry for entry in sys.path if entry]
    for name in ("StewartPlatform", "NMPC"):
        host = FmuHost(fmu_dir / f"{name}.fmu", f"path_{name}")
        try:
            host.initialize()
            entries = [entry for entry in sys.path if entry]
            assert entries[: len(before)] == before, entries[:3]  # anything the FMU added comes after
        finally:
            host.close()


def test_a_scenario_of_the_plant_alone_runs_and_gets_the_metrics_that_apply(
    tmp_path: Path, fmu_dir: Path, capsys
) -> None:
    # It used to write results.csv and then fail: None of [Index(['trajectory.x_ref', ...])] are in the columns.
    folder = tmp_path / "plant_alone"
    folder.mkdir()
    connectors = "".join(
        f'<ssd:Connector name="{n}" kind="{k}"><ssc:Real /></ssd:Connector>'
        for n, k in [("F1", "input"), ("x", "output"), ("z", "output"), ("L1", "output")]
    )
    (folder / SSD_FILE).write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="plant_alone">'
        '<ssd:System name="plant_alone"><ssd:Elements>'
        f'<ssd:Component name="platform" source="{fmu_dir}/StewartPlatform.fmu" type="application/x-fmu-sharedlibrary">'
        f"<ssd:Connectors>{connectors}</ssd:Connectors></ssd:Component></ssd:Elements></ssd:System>"
        '<ssd:DefaultExperiment startTime="0" stopTime="0.2"><ssd:Annotations>'
        '<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
        '<osp:FixedStepAlgorithm baseStepSize="0.01" /></osp:Algorithm></ssc:Annotation></ssd:Annotations>'
        "</ssd:DefaultExperiment></ssd:SystemStructureDescription>"
    )
    out = tmp_path / "out"
    assert main(["run", str(folder), "--no-progress", "--out", str(out)]) == 0, capsys.readouterr().err
    metrics = _strict_json(out / "metrics.json")
    assert metrics["steps"] == 20 and "rms_position_error_m" not in metrics
    frame = pd.read_csv(out / "results.csv")
    assert frame["platform.z"].iloc[-1] < frame["platform.z"].iloc[0]  # no forces: it sinks
