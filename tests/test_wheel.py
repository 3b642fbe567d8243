"""The package as a user installs it: a wheel (not editable) in a fresh virtual environment.

`pip install .` must give a working tool: `init` makes a working folder whose FMUs carry the
status shim (whose header the wheel must ship) and whose scenarios run from there.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=False, timeout=900)
    assert result.returncode == 0, f"{' '.join(command)} failed:\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"
    return result


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``bin`` folder of a fresh virtual environment with the project's wheel installed."""
    folder = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(folder / "dist"), str(REPO)], folder)
    wheels = list((folder / "dist").glob("stewart_fmu-*.whl"))
    assert len(wheels) == 1, wheels
    with zipfile.ZipFile(wheels[0]) as wheel:
        names = wheel.namelist()
    assert "stewart_fmu/fmu/status_shim_functions.h" in names and "stewart_fmu/fmu/status_shim.c" in names
    _run([sys.executable, "-m", "venv", str(folder / "venv")], folder)
    bin_dir = folder / "venv" / "bin"
    _run([str(bin_dir / "pip"), "install", "--quiet", str(wheels[0])], folder)
    return bin_dir


def test_installed_wheel_builds_fmus_with_the_shim_and_runs_a_scenario(installed: Path, tmp_path: Path) -> None:
    tool = str(installed / "stewart-fmu")
    # Not the checkout's code: the installed package, from a folder outside the repository.
    where = _run([str(installed / "python"), "-c", "import stewart_fmu; print(stewart_fmu.__file__)"], tmp_path)
    assert "site-packages" in where.stdout and str(REPO) not in where.stdout
    # `init` gives a pip user the checkout's folders: FMUs built, scenarios, sweeps, sample inputs.
    init = _run([tool, "init", "work"], tmp_path)
    assert "warning" not in init.stderr, init.stderr  # no shim or compiled library missing
    tmp_path = tmp_path / "work"
    for fmu in ("PID", "Trajectory", "StewartPlatform", "NMPC"):
        with zipfile.ZipFile(tmp_path / "fmus" / f"{fmu}.fmu") as archive:
            members = archive.namelist()
        assert f"binaries/linux64/{fmu}_pythonfmu.so" in members  # the status shim is in front of PythonFMU's
        assert not any(m.startswith("resources/stewart_fmu/cosim/") or m.endswith("cli.py") for m in members)
    for wanted in ("sweeps/quick.toml", "examples/plant_forces.csv", "scenarios/robustness/circle_push_nmpc"):
        assert (tmp_path / wanted).exists(), wanted
    run = _run([tool, "run", "scenarios/circle_pid", "--stop-time", "1", "--no-progress", "--out", "out"], tmp_path)
    assert "RMS position error" in run.stdout
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 101  # header, then t = 0 .. 1 s
    # A bad parameter is still one readable line with exit 1 (the shim's fmi2Error, not fmi2Fatal).
    ssd = tmp_path / "scenarios" / "circle_pid" / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('<ssv:Real value="25.0"', '<ssv:Real value="-1"'))
    failed = subprocess.run(
        [tool, "run", "scenarios/circle_pid", "--stop-time", "0.1", "--no-progress", "--out", "bad"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert failed.returncode == 1
    message = failed.stderr.strip()
    assert message.startswith("error: ") and "kd" in message and len(message.splitlines()) == 1
