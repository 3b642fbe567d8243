"""No silent data loss: distinct runs keep their own results, no output replaces an input, no file is half written."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.metrics import compute_metrics
from stewart_fmu.cosim.ssp import SSD_FILE, ScenarioError, load_scenario
from stewart_fmu.files import atomic_path
from stewart_fmu.studies.animation import PlatformAnimation
from stewart_fmu.studies.catalogue import LoopSpec, scenario_xml, system_xml
from stewart_fmu.sweep.runner import ROWS, run_sweep
from stewart_fmu.sweep.spec import SweepError, load_sweep


def _pid_scenario(folder: Path, fmu_dir: Path, kd: float) -> Path:
    folder.mkdir(parents=True)
    text = scenario_xml("circle", "pid", fmu_folder=str(fmu_dir)).replace(
        '<ssv:Real value="25.0"', f'<ssv:Real value="{kd!r}"'
    )
    (folder / SSD_FILE).write_text(text)
    return folder


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_two_scenarios_of_one_name_are_two_runs(tmp_path: Path, fmu_dir: Path) -> None:
    # Two circle_pid folders, kd 25 and 40: before, one run id, one row file, the first run twice.
    soft = _pid_scenario(tmp_path / "soft" / "circle_pid", fmu_dir, 25.0)
    stiff = _pid_scenario(tmp_path / "stiff" / "circle_pid", fmu_dir, 40.0)
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(
        f"[sweep]\nscenarios = [{json.dumps(str(soft))}, {json.dumps(str(stiff))}]\nstop_time = 0.5\n"
    )
    frame = run_sweep(load_sweep(sweep_file), tmp_path / "out", workers=1, progress=False, say=lambda _: None)
    assert frame["run_id"].is_unique and len(frame) == 2
    assert len(list((tmp_path / "out" / ROWS).glob("*.json"))) == 2
    alone = {kd: Master(load_scenario(folder), progress=False).run(0.5) for kd, folder in ((25.0, soft), (40.0, stiff))}
    forces = [compute_metrics(run)["max_abs_force_N"] for run in alone.values()]
    assert forces[0] != forces[1]  # the two scenarios do differ ...
    assert sorted(frame["max_abs_force_N"]) == sorted(forces)  # ... and each has its own row


def test_the_same_run_twice_in_a_sweep_is_refused(tmp_path: Path, fmu_dir: Path) -> None:
    folder = _pid_scenario(tmp_path / "circle_pid", fmu_dir, 25.0)
    sweep_file = tmp_path / "sweep.toml"
    listed = json.dumps(str(folder))
    sweep_file.write_text(f'[sweep]\nscenarios = [{listed}]\n[grid]\n"controller.kd" = [25.0, 30.0, 25.0]\n')
    with pytest.raises(SweepError, match="runs 1 and 3 are the same run"):
        load_sweep(sweep_file)


@pytest.fixture
def copied(tmp_path: Path, fmu_dir: Path) -> tuple[Path, Path]:
    """The circle_pid scenario with its own copies of the FMUs (so a test may try to overwrite them)."""
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for name in ("Trajectory", "PID", "StewartPlatform"):
        shutil.copy(fmu_dir / f"{name}.fmu", fmus)
    folder = tmp_path / "circle_pid"
    folder.mkdir()
    (folder / SSD_FILE).write_text(scenario_xml("circle", "pid", fmu_folder=str(fmus)))
    return folder, fmus


@pytest.mark.parametrize("command", ["export-ssp", "export-fmu"])
@pytest.mark.parametrize("target", ["fmu", "ssd"])
def test_an_export_never_replaces_its_input(
    copied: tuple[Path, Path], capsys: pytest.CaptureFixture, command: str, target: str
) -> None:
    folder, fmus = copied
    victim = fmus / "PID.fmu" if target == "fmu" else folder / SSD_FILE
    before = _digest(victim)
    assert main([command, str(folder), "--out", str(victim)]) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"error: --out {victim}: that is an input of this command") and "\n" not in error
    assert _digest(victim) == before


def test_a_movie_never_replaces_the_results_it_shows(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.csv").write_text("time\n0.0\n")
    before = _digest(run / "results.csv")
    assert main(["animate", str(run), "--out", str(run / "results.csv")]) == 1
    assert "that is an input of this command" in capsys.readouterr().err
    assert _digest(run / "results.csv") == before


def test_a_write_that_fails_leaves_the_old_file_and_no_partial_one(tmp_path: Path) -> None:
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as temporary:
        temporary.write_text("half of a new fi")
        raise KeyboardInterrupt
    assert target.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_a_written_file_has_the_permissions_a_plain_write_gives(tmp_path: Path) -> None:
    fresh, kept = tmp_path / "fresh.json", tmp_path / "private.json"
    kept.write_text("old")
    kept.chmod(0o600)
    previous = os.umask(0o027)
    try:
        for target in (fresh, kept):
            with atomic_path(target) as temporary:
                temporary.write_text("new")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o640  # 0o666 less the umask, as open() gives
    assert stat.S_IMODE(kept.stat().st_mode) == 0o600  # a replaced file keeps its own
    assert fresh.read_text() == kept.read_text() == "new"


def test_an_interrupted_movie_leaves_the_old_movie(tmp_path: Path, fmu_dir: Path) -> None:
    # Before, an interrupted animate over an existing movie left it 0 bytes long.
    folder = tmp_path / "circle_pid"
    folder.mkdir()
    (folder / SSD_FILE).write_text(scenario_xml("circle", "pid", fmu_folder=str(fmu_dir)))
    run = tmp_path / "run"
    assert main(["run", str(folder), "--out", str(run), "--stop-time", "4", "--no-progress"]) == 0
    movie = tmp_path / "movie.mp4"
    movie.write_bytes(b"the old movie")
    # A long movie (10001 frames: minutes even at the renderer's pace), streamed to ffmpeg, so its
    # temporary file appears as it starts: the signal comes once it is being written.
    movie_options = ["--out", str(movie), "--speed", "0.01", "--no-progress"]
    command = [sys.executable, "-m", "stewart_fmu.cli", "animate", str(run), *movie_options]
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    known = {"circle_pid", "movie.mp4", "run"}
    deadline = time.monotonic() + 120
    while not {p.name for p in tmp_path.iterdir()} - known and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # (a few frames into it)
    child.send_signal(signal.SIGINT)
    _, error = child.communicate(timeout=120)
    assert child.returncode == 130, error
    assert error.strip() == "error: interrupted by SIGINT"
    assert movie.read_bytes() == b"the old movie"
    assert {p.name for p in tmp_path.iterdir()} == known


def test_a_sigint_while_animate_loads_its_libraries_is_not_lost(
    tmp_path: Path, fmu_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Before, a SIGINT inside a C extension's import became an ImportError that the library's
    # optional import swallowed, and the movie went on rendering: 2 in 75 interrupts in the first
    # 4 s of `animate` were lost, and the test above hung once that way.
    run = tmp_path / "run"
    assert (
        main(
            [
                "run",
                str(_pid_scenario(tmp_path / "circle_pid", fmu_dir, 25.0)),
                "--out",
                str(run),
                "--stop-time",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    movie = tmp_path / "movie.mp4"
    movie.write_bytes(b"the old movie")
    loads = PlatformAnimation.__init__

    def loading_a_library_that_swallows_the_interrupt(self: PlatformAnimation, *args: object, **kw: object) -> None:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # (where the handler runs)
        except KeyboardInterrupt:
            pass
        loads(self, *args, **kw)

    monkeypatch.setattr(PlatformAnimation, "__init__", loading_a_library_that_swallows_the_interrupt)
    assert main(["animate", str(run), "--out", str(movie), "--no-progress"]) == 128 + signal.SIGINT
    assert movie.read_bytes() == b"the old movie"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["circle_pid", "movie.mp4", "run"]


def test_results_keep_every_time_of_a_run_that_starts_at_epoch_time(tmp_path: Path, fmu_dir: Path) -> None:
    # 12 significant digits gave 13 distinct times in 126 rows for 1.7e9 s + k ms.
    start, step, steps = 1.7e9, 0.001, 125
    text = system_xml("epoch", [LoopSpec("circle", "pid")], fmu_folder=str(fmu_dir), stop_time=start + steps * step)
    text = text.replace('startTime="0"', f'startTime="{start!r}"').replace(
        'baseStepSize="0.01"', f'baseStepSize="{step}"'
    )
    folder = tmp_path / "epoch"
    folder.mkdir()
    (folder / SSD_FILE).write_text(text)
    assert main(["run", str(folder), "--out", str(tmp_path / "out"), "--no-progress"]) in (0, 1)
    times = pd.read_csv(tmp_path / "out" / "results.csv")["time"].to_numpy()
    assert len(np.unique(times)) == len(times) == steps + 1
    assert np.array_equal(times, start + np.arange(steps + 1) * step)


def test_an_input_with_two_connections_is_refused(tmp_path: Path, fmu_dir: Path) -> None:
    text = scenario_xml("circle", "pid", fmu_folder=str(fmu_dir))
    extra = '<ssd:Connection startElement="controller" startConnector="F2" endElement="platform" endConnector="F1" />'
    text = text.replace("</ssd:Connections>", f"{extra}</ssd:Connections>")
    (tmp_path / SSD_FILE).write_text(text)
    with pytest.raises(ScenarioError, match=r"input platform\.F1 has two connections, from controller\.F1 and co"):
        load_scenario(tmp_path)


def test_hold_forces_writes_its_numbers_exactly(tmp_path: Path) -> None:
    out = tmp_path / "forces.csv"
    assert main(["hold-forces", "--out", str(out), "--duration", "0.5", "--step", "0.001"]) == 0
    frame = pd.read_csv(out)
    assert np.array_equal(frame["time"].to_numpy(), np.arange(501) * 0.001)
