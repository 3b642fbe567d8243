"""Bounded resources: what an archive unpacks to, how many runs a sweep lists, how long a run or table may be."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart_fmu.cli import main
from stewart_fmu.cosim.ssp import SSD_FILE
from stewart_fmu.cosim.ssp_archive import export_ssp
from stewart_fmu.cosim.unpacking import ArchiveError, unpack
from stewart_fmu.studies.catalogue import scenario_xml
from stewart_fmu.sweep import spec
from stewart_fmu.sweep.spec import SweepError, load_sweep


def _cli(*arguments: str, cache: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    environment = {**os.environ, "STEWART_FMU_CACHE": str(cache)}
    command = [sys.executable, "-m", "stewart_fmu.cli", *arguments]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=environment, check=False)


@pytest.fixture
def archive(tmp_path: Path, fmu_dir: Path) -> Path:
    folder = tmp_path / "circle_pid"
    folder.mkdir()
    (folder / SSD_FILE).write_text(scenario_xml("circle", "pid", fmu_folder=str(fmu_dir)))
    return export_ssp(folder, tmp_path / "circle_pid.ssp")


def test_an_archive_that_unpacks_to_gigabytes_is_refused_and_leaves_nothing(tmp_path: Path, archive: Path) -> None:
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            target.writestr(item, source.read(item))
        with target.open("resources/padding.bin", "w") as padding:  # 256 MiB of zeros: about 250 kB packed
            for _ in range(256):
                padding.write(bytes(2**20))
    assert bomb.stat().st_size < 2 * archive.stat().st_size + 2**20
    cache = tmp_path / "cache"
    result = _cli("run", str(bomb), "--out", str(tmp_path / "out"), "--no-progress", cache=cache)
    assert result.returncode == 1
    assert result.stderr.strip().startswith("error: ") and "\n" not in result.stderr.strip()
    assert "not a ZIP bomb" in result.stderr
    assert not (cache / "ssp").exists() or list((cache / "ssp").iterdir()) == []


def test_a_corrupt_archive_is_one_line_and_leaves_no_partial_folder(tmp_path: Path, archive: Path) -> None:
    data = bytearray(archive.read_bytes())
    with zipfile.ZipFile(archive) as packed:
        member = packed.getinfo(SSD_FILE)
    data[member.header_offset + 30 + len(SSD_FILE) + 10] ^= 0xFF  # a byte of the SSD's packed data
    corrupt = tmp_path / "corrupt.ssp"
    corrupt.write_bytes(bytes(data))
    cache = tmp_path / "cache"
    result = _cli("run", str(corrupt), "--out", str(tmp_path / "out"), "--no-progress", cache=cache)
    assert result.returncode == 1 and result.stderr.count("\n") == 1, result.stderr
    assert "cannot unpack it" in result.stderr
    assert list((cache / "ssp").iterdir()) == []


def test_two_runs_of_one_archive_started_together_both_run(tmp_path: Path, archive: Path) -> None:
    # Before, one of the two failed on the other's ".partial" folder (2 of 2 trials).
    cache = tmp_path / "cache"
    environment = {**os.environ, "STEWART_FMU_CACHE": str(cache)}
    children = [
        subprocess.Popen(
            [sys.executable, "-m", "stewart_fmu.cli", "run", str(archive), "--out", str(tmp_path / f"out{k}")]
            + ["--stop-time", "0.1", "--no-progress"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=environment,
        )
        for k in range(2)
    ]
    results = [(child.wait(timeout=300), child.stderr.read()) for child in children]
    assert [code for code, _ in results] == [0, 0], results
    assert len([p for p in (cache / "ssp").iterdir() if not p.name.startswith(".")]) == 1


names = st.text(alphabet="ab./\\", min_size=1, max_size=12)


@pytest.mark.filterwarnings("ignore:Duplicate name")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(members=st.lists(st.tuples(names, st.binary(max_size=64)), min_size=1, max_size=5), flip=st.booleans())
def test_any_archive_unpacks_inside_its_folder_or_leaves_nothing(
    tmp_path: Path, members: list[tuple[str, bytes]], flip: bool
) -> None:
    case = tmp_path / f"case{time.monotonic_ns()}"
    case.mkdir()
    path = case / "random.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as packed:
        for name, data in members:
            packed.writestr(name, data)
    if flip:  # a byte of the first member's packed data: a bad CRC or deflate stream
        data = bytearray(path.read_bytes())
        data[30 + len(members[0][0].encode()) + min(2, len(members[0][1]))] ^= 0x55
        path.write_bytes(bytes(data))
    destination = case / "out"
    try:
        unpack(path, destination)
    except ArchiveError:
        assert not destination.exists()  # nothing left behind
    else:
        written = [p for p in case.rglob("*") if p.is_file()]
        assert all(p == path or destination in p.parents for p in written)


def test_a_sweep_of_a_billion_runs_is_refused_before_anything_is_built(
    tmp_path: Path, fmu_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Refused from the counts: neither a grid's values nor the runs are made (before, a wall-time
    # bound stood for this).
    real_linspace = spec.np.linspace

    def bounded_linspace(start: float, stop: float, count: int) -> object:
        if count > spec.MAX_RUNS:
            raise AssertionError(f"a grid of {count} values was made")
        return real_linspace(start, stop, count)

    def no_runs(sweep: object) -> list:
        raise AssertionError("the runs were made")

    monkeypatch.setattr(spec, "sweep_runs", no_runs)
    monkeypatch.setattr(spec.np, "linspace", bounded_linspace)
    folder = tmp_path / "circle_pid"
    folder.mkdir()
    (folder / SSD_FILE).write_text(scenario_xml("circle", "pid", fmu_folder=str(fmu_dir)))
    bodies = {
        "linspace": '[grid]\n"controller.kd" = {linspace = [20.0, 30.0, 1000000000]}\n',
        "product": '[grid]\n"controller.kd" = {linspace = [20.0, 30.0, 40000]}\n'
        '"controller.kp" = {linspace = [100.0, 300.0, 40000]}\n',
        "samples": 'samples = 1000000000\n[random]\n"controller.kd" = {uniform = [20.0, 30.0]}\n',
    }
    for kind, body in bodies.items():
        sweep = tmp_path / f"{kind}.toml"
        sweep.write_text(f"[sweep]\nscenarios = [{str(folder)!r}]\n".replace("'", '"') + body)
        with pytest.raises(SweepError, match="allowed: 1 to 100000|allowed at most 100000"):
            load_sweep(sweep)
    monkeypatch.undo()
    raised = tmp_path / "raised.toml"
    raised.write_text(
        f'[sweep]\nscenarios = ["{folder}"]\nmax_runs = 200000\n[grid]\n"controller.kd" = '
        "{linspace = [20.0, 30.0, 150000]}\n"
    )
    assert len(load_sweep(raised).runs) == 150_000  # a stated limit, which a sweep may raise


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["inverse-dynamics", "circle", "--duration", "1e9", "--step", "1e-9"], "allowed at most 10000000"),
        (["hold-forces", "--duration", "1e9", "--step", "1e-9"], "allowed at most 10000000"),
        (["run", "scenarios/circle_pid", "--stop-time", "1e300"], "allowed at most 5000000 steps"),
        (["run", "scenarios/circle_pid", "--stop-time", "1e307"], "allowed at most 5000000 steps"),
    ],
)
def test_a_command_refuses_to_allocate_or_compute_without_bound(
    tmp_path: Path, capsys: pytest.CaptureFixture, arguments: list[str], message: str
) -> None:
    root = Path(__file__).resolve().parents[1]
    arguments = [str(root / a) if a.startswith("scenarios/") else a for a in arguments]
    out = ["--out", str(tmp_path / ("forces.csv" if arguments[0] == "hold-forces" else "out"))]
    start = time.perf_counter()
    assert main([*arguments, *out]) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "\n" not in error and message in error, error
    assert time.perf_counter() - start < 30.0


def test_a_scenario_with_a_vanishing_step_is_one_line(
    tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    # Before: OverflowError from round(inf) (a step of 5e-324 s).
    text = scenario_xml("circle", "pid", fmu_folder=str(fmu_dir)).replace(
        'baseStepSize="0.01"', 'baseStepSize="5e-324"'
    )
    (tmp_path / SSD_FILE).write_text(text)
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    assert "allowed at most 5000000 steps" in capsys.readouterr().err


_VALUES = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet="abc_.-", max_size=8),
    st.booleans(),
)
_ANYTHING = st.one_of(
    _VALUES,
    st.lists(_VALUES, max_size=4),
    st.dictionaries(
        st.sampled_from(["linspace", "uniform", "normal", "lognormal", "x"]), st.lists(_VALUES, max_size=4)
    ),
)
_NUMBER = st.floats(min_value=-100.0, max_value=100.0)


def _mostly(valid: st.SearchStrategy) -> st.SearchStrategy:
    """Four times in five a well-formed entry, else anything (so that both ends are reached)."""
    return st.sampled_from([True, True, True, True, False]).flatmap(lambda ok: valid if ok else _ANYTHING)


_GRID = _mostly(
    st.one_of(
        st.lists(_NUMBER, min_size=1, max_size=3),
        st.builds(lambda a, b, n: {"linspace": [a, b, n]}, _NUMBER, _NUMBER, st.integers(1, 4)),
    )
)
_DRAW = _mostly(
    st.builds(lambda kind, a, b: {kind: [a, b]}, st.sampled_from(["uniform", "normal", "lognormal"]), _NUMBER, _NUMBER)
)
_HEAD = {
    "stop_time": _mostly(st.floats(min_value=0.01, max_value=5.0)),
    "combine": _mostly(st.sampled_from(["product", "zip"])),
    "samples": _mostly(st.integers(0, 4)),
    "seed": _mostly(st.integers(0, 10)),
    "max_runs": _mostly(st.integers(1, 50)),
}


def _toml(value: object) -> str:
    """A value as TOML writes it (inf and nan included), or a string that TOML may refuse."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return (
            "nan" if value != value else ("inf" if value > 0 else "-inf") if abs(value) == float("inf") else repr(value)
        )
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    return str(value)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    head=st.fixed_dictionaries({}, optional=_HEAD),
    grid=st.dictionaries(st.sampled_from(["controller.kd", "platform.m_platform", "a.b.c"]), _GRID, max_size=2),
    random=st.dictionaries(st.sampled_from(["controller.kp", "platform.I_platform_xx", "x"]), _DRAW, max_size=2),
)
def test_any_sweep_file_is_read_or_refused_in_one_line(tmp_path: Path, head: dict, grid: dict, random: dict) -> None:
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "circle_pid"
    lines = ["[sweep]", f"scenarios = [{_toml(str(scenario))}]"]
    lines += [f"{k} = {_toml(v)}" for k, v in head.items()]
    lines += ["[grid]", *(f'"{k}" = {_toml(v)}' for k, v in grid.items())]
    lines += ["[random]", *(f'"{k}" = {_toml(v)}' for k, v in random.items())]
    path = tmp_path / "random.toml"
    path.write_text("\n".join(lines) + "\n")
    try:
        sweep = load_sweep(path)
    except SweepError as error:
        assert str(error) and "\n" not in str(error)
    else:
        assert 1 <= len(sweep.runs) <= 100_000
        assert len({run.run_id for run in sweep.runs}) == len(sweep.runs)
