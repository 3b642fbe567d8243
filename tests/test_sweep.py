"""Sweeps on Dask: the same metrics as single runs, a real scheduler, a killed worker, resume, bad files."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.ssp import SSD_FILE
from stewart_fmu.studies.catalogue import scenario_xml
from stewart_fmu.sweep.check import check_sweep
from stewart_fmu.sweep.runner import ATTEMPTS, ROWS, run_sweep
from stewart_fmu.sweep.spec import SweepError, load_sweep
from stewart_fmu.sweep.task import STATUS_COMPLETED, run_one

# Wall times differ from run to run; everything else is deterministic.
_WALL = {
    "wall_time_s",
    "worker",
    "attempts",
    "solve_time_median_s",
    "solve_time_max_s",
    "preparation_time_median_s",
    "step_time_median_s",
    "step_time_max_s",
}


def _scenarios(folder: Path, fmu_dir: Path, *names: str) -> list[str]:
    for name in names:
        trajectory, controller = name.rsplit("_", 1)
        (folder / name).mkdir(parents=True, exist_ok=True)
        (folder / name / SSD_FILE).write_text(scenario_xml(trajectory, controller, fmu_folder=str(fmu_dir)))
    return [str(folder / name) for name in names]


def _sweep_file(folder: Path, body: str, scenarios: list[str]) -> Path:
    listed = ", ".join(json.dumps(s) for s in scenarios)
    path = folder / "sweep.toml"
    path.write_text(f"[sweep]\nscenarios = [{listed}]\n{body}")
    return path


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """Four short PID runs: two platform masses, each with kd = 25 N s/m and with kd = 1 (a leg leaves)."""
    folder = tmp_path_factory.mktemp("sweep")
    scenarios = _scenarios(folder, fmu_dir, "circle_pid")
    grid = '[grid]\n"controller.kd" = [25.0, 1.0]\n"platform.m_platform" = [1.5, 1.8]\n'
    return _sweep_file(folder, f"stop_time = 1.5\n{grid}", scenarios)


def _bind_platform_mass(text: str, mass: float) -> str:
    """An SSD with ``m_platform`` bound on its platform component (which has no bindings of its own)."""
    start = text.index('<ssd:Component name="platform"')
    end = text.index("</ssd:Connectors>", start)
    connector = '<ssd:Connector name="m_platform" kind="parameter"><ssc:Real /></ssd:Connector>'
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet version="1.0" name="default"><ssv:Parameters><ssv:Parameter name="m_platform">'
        f'<ssv:Real value="{mass!r}" /></ssv:Parameter></ssv:Parameters>'
        "</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    closing = len("</ssd:Connectors>")
    return text[:end] + connector + "</ssd:Connectors>" + binding + text[end + closing :]


def _comparable(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=[c for c in frame if c in _WALL]).sort_values("run_id").reset_index(drop=True)


def test_local_cluster_sweep_equals_single_runs_and_keeps_failed_runs_as_rows(
    small: Path, tmp_path: Path, capsys
) -> None:
    sweep = check_sweep(load_sweep(small))
    frame = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, say=lambda _: None)
    assert len(frame) == 4 and set(frame["worker"]) and (frame["attempts"] == 1).all()
    failed = frame[frame["status"] == "failed"]
    assert set(failed["controller.kd"]) == {1.0} and failed["error"].str.contains("outside the stroke").all()
    assert (frame[frame["status"] == STATUS_COMPLETED]["controller.kd"] == 25.0).all()
    # The same runs one at a time through `stewart-fmu run` give the same metrics, exactly.
    for run in sweep.runs:
        values = dict(run.values)
        text = Path(run.scenario, SSD_FILE).read_text()
        text = text.replace('<ssv:Real value="25.0"', f'<ssv:Real value="{values["controller.kd"]!r}"')
        folder = tmp_path / run.run_id
        folder.mkdir()
        (folder / SSD_FILE).write_text(_bind_platform_mass(text, values["platform.m_platform"]))
        status = main(["run", str(folder), "--stop-time", "1.5", "--no-progress", "--out", str(folder / "out")])
        metrics = json.loads((folder / "out" / "metrics.json").read_text())
        row = frame[frame["run_id"] == run.run_id].iloc[0]
        assert (status == 0) == (row["status"] == STATUS_COMPLETED)
        for key, value in metrics.items():
            if key in _WALL or key == "failure":
                continue
            assert row[key] == value or (pd.isna(row[key]) and value is None), (run.run_id, key, row[key], value)
    capsys.readouterr()


def test_the_costliest_runs_are_handed_out_first_the_others_in_the_sweeps_order(small: Path, tmp_path: Path) -> None:
    # One worker runs the runs in the order they were handed out; each run's attempt marker is
    # stamped with the time it started. Cost: the platform mass (the sweep lists kd first).
    sweep = check_sweep(load_sweep(small))
    sweep.cost = lambda run: dict(run.values)["platform.m_platform"]
    out = tmp_path / "out"
    frame = run_sweep(sweep, out, workers=1, progress=False, say=lambda _: None)
    started = sorted(
        (int(marker.name.rsplit(".", 1)[1]), marker.name.split(".")[0]) for marker in (out / ATTEMPTS).iterdir()
    )
    by_id = {run.run_id: dict(run.values) for run in sweep.runs}
    order = [(by_id[run_id]["platform.m_platform"], by_id[run_id]["controller.kd"]) for _, run_id in started]
    assert order == [(1.8, 25.0), (1.8, 1.0), (1.5, 25.0), (1.5, 1.0)]
    assert list(frame["run_id"]) == [run.run_id for run in sweep.runs]  # the rows keep the sweep's order


def test_a_kept_run_has_its_figures_only_when_asked_for(small: Path, tmp_path: Path) -> None:
    run = check_sweep(load_sweep(small)).runs[0]
    rows = {}
    for figures in (False, True):
        keep = tmp_path / f"figures_{figures}"
        rows[figures] = run_one(run, 0.5, str(tmp_path), str(keep), figures=figures)
        kept = keep / run.run_id
        assert len(pd.read_csv(kept / "results.csv")) == 51
        assert json.loads((kept / "metrics.json").read_text())["rms_position_error_m"] > 0
        assert sorted(path.name for path in kept.glob("*.png")) == (
            ["errors.png", "forces.png", "path_3d.png", "tracking.png"] if figures else []
        )
    assert {k: v for k, v in rows[False].items() if k not in _WALL} == {
        k: v for k, v in rows[True].items() if k not in _WALL
    }


def test_resume_runs_only_what_is_missing(small: Path, tmp_path: Path) -> None:
    sweep = check_sweep(load_sweep(small))
    out = tmp_path / "out"
    said: list[str] = []
    first = run_sweep(sweep, out, workers=1, progress=False, say=said.append)
    kept = sorted((out / ROWS).glob("*.json"))
    kept[0].unlink()  # as if the sweep had been interrupted before this run finished
    stamps = {p.name: p.stat().st_mtime_ns for p in kept[1:]}
    with pytest.raises(SweepError, match="add --resume"):
        run_sweep(sweep, out, workers=1, progress=False, say=said.append)
    again = run_sweep(sweep, out, workers=1, progress=False, resume=True, say=said.append)
    assert "4 runs, 3 done already, 1 to run" in said[-2] or any("3 done already, 1 to run" in s for s in said)
    assert {p.name: p.stat().st_mtime_ns for p in kept[1:]} == stamps  # the finished runs were not run again
    assert _comparable(again).equals(_comparable(first))
    assert (out / "runs.parquet").is_file() and len(pd.read_parquet(out / "runs.parquet")) == 4


def _start(command: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(command, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True)


def test_real_scheduler_and_a_worker_killed_mid_sweep(fmu_dir: Path, tmp_path: Path) -> None:
    # A scheduler and two workers on 127.0.0.1, as a user starts them; one worker is killed while it runs a task.
    dask = str(Path(sys.executable).with_name("dask"))
    address_file = tmp_path / "scheduler.json"
    scheduler = _start(
        [
            dask,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(address_file),
        ],
        tmp_path / "scheduler.log",
    )
    workers = []
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(address_file.read_text())["address"]
        for i in range(2):
            workers.append(
                _start(
                    [
                        dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                    ],
                    tmp_path / f"worker{i}.log",
                )
            )
        scenarios = _scenarios(tmp_path, fmu_dir, "circle_pid")
        sweep_file = _sweep_file(
            tmp_path, 'stop_time = 3.0\n[grid]\n"platform.m_platform" = [1.4, 1.5, 1.6, 1.7, 1.8, 1.9]\n', scenarios
        )
        out = tmp_path / "out"
        sweep = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "stewart_fmu.cli",
                "sweep",
                str(sweep_file),
                "--scheduler",
                address,
                "--out",
                str(out),
                "--no-progress",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        # Kill the worker process that is running a run which has not finished.
        killed = None
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and sweep.poll() is None:
            finished = {p.stem for p in (out / ROWS).glob("*.json")} if (out / ROWS).exists() else set()
            for marker in (out / "attempts").glob("*") if (out / "attempts").exists() else []:
                run_id, pid = marker.name.split(".")[:2]
                if run_id not in finished and finished:
                    os.kill(int(pid), signal.SIGKILL)
                    killed = run_id
                    break
            time.sleep(0.05)
        stdout, stderr = sweep.communicate(timeout=300)
        assert sweep.returncode == 0, stderr[-3000:]
        assert killed is not None, "no worker was caught mid-run"
        frame = pd.read_csv(out / "runs.csv")
        assert len(frame) == 6 and frame["run_id"].is_unique and (frame["status"] == STATUS_COMPLETED).all()
        # Retried on another worker, and counted (a run the killed worker had finished but not yet
        # reported is run again too).
        assert frame.loc[frame["run_id"] == killed, "attempts"].item() == 2
        retried = int(re.search(r"(\d+) retried", stdout).group(1))
        assert retried == (frame["attempts"] > 1).sum() >= 1
    finally:
        for process in [*workers, scheduler]:
            os.killpg(process.pid, signal.SIGTERM)
        for process in [*workers, scheduler]:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)


@pytest.mark.parametrize(
    "body, words",
    [
        ('[grid]\n"plant.m_platform" = [1.5]\n', "has no component 'plant'"),
        ('[grid]\n"platform.mass" = [1.5]\n', "has no parameter 'mass'"),
        ('[grid]\n"platform.m_platform" = [1.5, -1.0]\n', "m_platform = -1.0 is refused by StewartPlatform.fmu"),
        ('[grid]\n"platform.m_platform" = []\n', "the list of values is empty"),
        ('[grid]\n"platform.m_platform" = {linspace = [1, 2, 0]}\n', "linspace count = 0; allowed: 1 to"),
        ('samples = -3\n[random]\n"platform.m_platform" = {normal = [1.5, 0.1]}\n', "sweep.samples = -3"),
        ('[grid]\n"controller.horizon" = [10.5]\n', "is not a value of its type"),
        ('[grid]\n"platform.m_platform" = [true]\n', "is not a value of its type"),
        ('[random]\n"platform.m_platform" = {triangle = [1, 2]}\n', "allowed: {uniform"),
    ],
)
def test_bad_sweep_files_are_one_line_before_anything_runs(
    tmp_path: Path, fmu_dir: Path, capsys, body: str, words: str
) -> None:
    scenarios = _scenarios(tmp_path, fmu_dir, "circle_pid" if "horizon" not in body else "circle_nmpc")
    path = _sweep_file(tmp_path, body, scenarios)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 1
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and words in error, error
    assert not (tmp_path / "out").exists()  # nothing ran


def test_shipped_sweeps_resolve() -> None:
    repo = Path(__file__).resolve().parents[1]
    counts = {path.stem: len(load_sweep(path).runs) for path in sorted((repo / "sweeps").glob("*.toml"))}
    assert counts == {"horizon": 6, "monte_carlo": 400, "payload": 32, "quick": 6}
    draws = load_sweep(repo / "sweeps" / "monte_carlo.toml").runs
    masses = [dict(r.values)["platform.m_platform"] for r in draws[:200]]
    assert abs(sum(masses) / 200 - 1.5) < 0.05 and masses == [
        dict(r.values)["platform.m_platform"] for r in draws[200:]
    ]
