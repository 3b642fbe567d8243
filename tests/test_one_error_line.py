"""One error line and exit status 1, never a traceback: bad files, bad sweeps, bad arguments, unreachable poses."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.ssp import SSD_FILE
from stewart_fmu.studies.catalogue import scenario_xml
from stewart_fmu.sweep.runner import ROWS, run_sweep
from stewart_fmu.sweep.spec import load_sweep


def _one_line(capsys: pytest.CaptureFixture, *words: str) -> str:
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "\n" not in error and "Traceback" not in error, error
    for word in words:
        assert word in error, (word, error)
    return error


def _pid(folder: Path, fmu_dir: Path, fmus: Path | None = None) -> Path:
    folder.mkdir(parents=True)
    (folder / SSD_FILE).write_text(scenario_xml("circle", "pid", fmu_folder=str(fmus or fmu_dir)))
    return folder


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (b'guid="', b'notguid="', ("is not a valid FMU",)),  # no GUID: fmpy's ValidationError before
        (b'fmiVersion="2.0"', b'fmiVersion="1.0"', ("is not a valid FMU",)),
    ],
)
def test_an_fmu_fmpy_will_not_read_is_one_line(
    tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture, old: bytes, new: bytes, words: tuple[str, ...]
) -> None:
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for name in ("Trajectory", "StewartPlatform"):
        (fmus / f"{name}.fmu").write_bytes((fmu_dir / f"{name}.fmu").read_bytes())
    with zipfile.ZipFile(fmu_dir / "PID.fmu") as source, zipfile.ZipFile(fmus / "PID.fmu", "w") as target:
        for item in source.infolist():
            data = source.read(item)
            target.writestr(item, data.replace(old, new, 1) if item.filename == "modelDescription.xml" else data)
    folder = _pid(tmp_path / "circle_pid", fmu_dir, fmus)
    assert main(["run", str(folder), "--out", str(tmp_path / "out"), "--stop-time", "0.1", "--no-progress"]) == 1
    _one_line(capsys, *words)


def _sweep(tmp_path: Path, fmu_dir: Path, body: str) -> Path:
    folder = _pid(tmp_path / "circle_pid", fmu_dir)
    path = tmp_path / "sweep.toml"
    path.write_text(f"[sweep]\nscenarios = [{json.dumps(str(folder))}]\n{body}")
    return path


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ('samples = 2\n[random]\n"controller.kd" = {uniform = [20.0, inf]}\n', ("two finite numbers",)),
        ('[grid]\n"controller.kd" = {linspace = [20.0, nan, 3]}\n', ("a finite start and stop",)),
        ("stop_time = 0.015\n", ("not a whole number", "0.01 s")),  # before: every run failed, exit 0
        ("stop_time = 1e307\n", ("allowed at most 5000000 steps",)),
    ],
)
def test_a_sweep_that_cannot_run_is_refused_up_front(
    tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture, body: str, words: tuple[str, ...]
) -> None:
    path = _sweep(tmp_path, fmu_dir, body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    _one_line(capsys, *words)
    assert not (tmp_path / "out" / ROWS).exists()  # nothing ran


@pytest.mark.parametrize("garbage", [b'{"run_id": "circle_pid-', b"[1, 2, 3]", b"\xff\xfe"])
def test_resume_redoes_the_run_of_a_row_file_it_cannot_read(tmp_path: Path, fmu_dir: Path, garbage: bytes) -> None:
    path = _sweep(tmp_path, fmu_dir, 'stop_time = 0.2\n[grid]\n"controller.kd" = [25.0, 26.0]\n')
    out = tmp_path / "out"
    quiet: list[str] = []
    run_sweep(load_sweep(path), out, workers=1, progress=False, say=quiet.append)
    victim = sorted((out / ROWS).glob("*.json"))[0]
    victim.write_bytes(garbage)  # a row cut short, or not a row at all
    said: list[str] = []
    frame = run_sweep(load_sweep(path), out, workers=1, resume=True, progress=False, say=said.append)
    assert len(frame) == 2 and frame["run_id"].is_unique
    assert any("is not a run's row" in line and "done again" in line for line in said), said
    assert any("1 to run" in line for line in said), said
    assert victim.with_name(victim.name + ".corrupt").read_bytes() == garbage  # kept aside, not destroyed


@pytest.mark.parametrize("address", ["nonsense://x", "tcp://[::1", "tcp://127.0.0.1:9"])
def test_a_scheduler_that_is_not_there_is_said_within_seconds(
    tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture, address: str
) -> None:
    # Before: ValueError tracebacks, and 22 s before an unreachable one was given up.
    path = _sweep(tmp_path, fmu_dir, "stop_time = 0.2\n")
    start = time.perf_counter()
    arguments = ["sweep", str(path), "--out", str(tmp_path / "out"), "--no-progress"]
    assert main([*arguments, "--scheduler", address, "--scheduler-timeout", "2"]) == 1
    _one_line(capsys, f"--scheduler {address}: cannot connect")
    assert time.perf_counter() - start < 15.0


@pytest.mark.parametrize(
    ("arguments", "words"),
    [
        (["animate", "RUN", "--duration", "-5"], ("--duration -5 s",)),
        (["linearise", "--pose", "3", "3", "3", "0", "0", "0"], ("outside the stroke",)),  # before: exit 0, no word
        (["run"], ("the following arguments are required: scenario",)),  # before: argparse's usage and exit 2
        (["run", "x", "--stop-time", "soon"], ("--stop-time: invalid float value",)),
        (["frobnicate"], ("invalid choice: 'frobnicate'",)),
        (["run", "x", "--out", "/"], ("the file system's root",)),
    ],
)
def test_bad_arguments_are_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture, arguments: list[str], words: tuple[str, ...]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.csv").write_text("time,platform.x\n0.0,0.0\n0.01,0.0\n")
    arguments = [str(run) if a == "RUN" else a for a in arguments]
    if arguments[0] == "linearise":
        arguments += ["--out", str(tmp_path / "linear")]
    assert main(arguments) == 1
    _one_line(capsys, *words)


def test_a_home_folder_out_is_expanded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Before, --out '~/x' made a folder named "~" in the working folder.
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    assert main(["inverse-dynamics", "circle", "--duration", "0.1", "--out", "~/forces"]) == 0
    assert (tmp_path / "home" / "forces" / "inverse_dynamics_circle.csv").is_file()
    assert not (tmp_path / "~").exists()


def test_version_is_printed_by_the_tool_and_every_command(capsys: pytest.CaptureFixture) -> None:
    from importlib.metadata import version

    from stewart_fmu.cli import build_parser

    result = subprocess.run([sys.executable, "-m", "stewart_fmu.cli", "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == f"stewart-fmu {version('stewart-fmu')}"
    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    for name in commands:
        with pytest.raises(SystemExit) as exit_status:
            main([name, "--version"])
        assert exit_status.value.code == 0 and capsys.readouterr().out.strip().endswith(version("stewart-fmu")), name
