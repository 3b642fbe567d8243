"""The package as a user installs it: a wheel (not editable) in a fresh virtual environment.

`pip install .` must give a working tool: `init` makes a working folder whose FMUs carry the
status shim (whose header the wheel must ship) and native twins (whose C the wheel must ship),
and whose scenarios run from there.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stewart_fmu.names import FORCE_NAMES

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


@pytest.fixture(scope="module")
def initialised(installed: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A working folder made by the installed tool's ``init`` (outside the repository), and what it told stderr."""
    folder = tmp_path_factory.mktemp("user")
    init = _run([str(installed / "stewart-fmu"), "init", "work"], folder)
    return folder / "work", init.stderr


def test_installed_wheel_builds_fmus_with_the_shim_and_runs_a_scenario(
    installed: Path, initialised: tuple[Path, str]
) -> None:
    tool = str(installed / "stewart-fmu")
    work, told = initialised
    # Not the checkout's code: the installed package, from a folder outside the repository.
    where = _run([str(installed / "python"), "-c", "import stewart_fmu; print(stewart_fmu.__file__)"], work)
    assert "site-packages" in where.stdout and str(REPO) not in where.stdout
    # `init` gives a pip user the checkout's folders: FMUs built, scenarios, sweeps, sample inputs.
    assert "warning" not in told, told  # no shim or compiled library missing
    for fmu in ("PID", "Trajectory", "StewartPlatform", "NMPC"):
        with zipfile.ZipFile(work / "fmus" / f"{fmu}.fmu") as archive:
            members = archive.namelist()
        assert f"binaries/linux64/{fmu}_pythonfmu.so" in members  # the status shim is in front of PythonFMU's
        assert not any(m.startswith("resources/stewart_fmu/cosim/") or m.endswith("cli.py") for m in members)
    for wanted in ("sweeps/quick.toml", "examples/plant_forces.csv", "scenarios/robustness/circle_push_nmpc"):
        assert (work / wanted).exists(), wanted
    run = _run([tool, "run", "scenarios/circle_pid", "--stop-time", "1", "--no-progress", "--out", "out"], work)
    assert "RMS position error" in run.stdout
    rows = (work / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 101  # header, then t = 0 .. 1 s
    # A bad parameter is still one readable line with exit 1 (the shim's fmi2Error, not fmi2Fatal).
    ssd = work / "scenarios" / "circle_pid" / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('<ssv:Real value="25.0"', '<ssv:Real value="-1"'))
    failed = subprocess.run(
        [tool, "run", "scenarios/circle_pid", "--stop-time", "0.1", "--no-progress", "--out", "bad"],
        cwd=work,
        capture_output=True,
        text=True,
        check=False,
    )
    assert failed.returncode == 1
    message = failed.stderr.strip()
    assert message.startswith("error: ") and "kd" in message and len(message.splitlines()) == 1


def test_installed_wheel_builds_the_native_twins_which_give_the_pythonfmu_numbers(
    installed: Path, initialised: tuple[Path, str]
) -> None:
    tool = str(installed / "stewart-fmu")
    work = initialised[0]
    for fmu in ("StewartPlatform", "Trajectory", "NMPC", "PID", "Disturbance", "Sensors"):
        for suffix, binary in (("Native", f"binaries/linux64/{fmu}Native.so"), ("Native3", "binaries/x86_64-linux/")):
            with zipfile.ZipFile(work / "fmus" / f"{fmu}{suffix}.fmu") as archive:
                assert any(m.startswith(binary) for m in archive.namelist()), (fmu, suffix)
    # The NMPC loop from the installed package, every component PythonFMU, then every one native.
    tables = {}
    for flags in ([], ["--native"]):
        out = f"nmpc_out{len(flags)}"
        command = [tool, "run", "scenarios/circle_osc_nmpc", "--stop-time", "0.3", "--no-progress", "--out", out]
        _run(command + flags, work)
        tables[bool(flags)] = pd.read_csv(work / out / "results.csv")
    python, native = tables[False], tables[True]
    forces = [f"controller.{name}" for name in FORCE_NAMES]
    assert list(python.columns) == list(native.columns) and len(python) == len(native) == 31
    assert np.abs(python[forces].to_numpy() - native[forces].to_numpy()).max() < 1e-8
    assert np.abs(python[forces].to_numpy()).max() > 1.0  # (forces that move it)
