"""The FMUs in a plain C host: no Python in the host process, no environment set up for it."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import fmpy
import pytest
from fmpy import extract, read_model_description

from stewart_fmu.controllers import PID_SCENARIO_KD
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)

HOST_SOURCE = Path(__file__).parent / "c_host" / "host.c"


def _config(fmu_dir: Path, folder: Path) -> str:
    lines = []
    references = {}
    for fmu, prefix in (("Trajectory", "TRAJECTORY"), ("PID", "PID"), ("StewartPlatform", "PLANT"), ("NMPC", "NMPC")):
        path = str(fmu_dir / f"{fmu}.fmu")
        unzipped = Path(extract(path, unzipdir=str(folder / fmu)))
        description = read_model_description(path)
        references[prefix] = {v.name: v.valueReference for v in description.modelVariables}
        lines += [
            f'#define {prefix}_BINARY "{unzipped / "binaries" / "linux64" / (fmu + ".so")}"',
            f'#define {prefix}_GUID "{description.guid}"',
            f'#define {prefix}_RESOURCES "{(unzipped / "resources").as_uri()}"',
        ]

    def array(name: str, prefix: str, names: tuple[str, ...]) -> str:
        values = ", ".join(str(references[prefix][n]) for n in names)
        return f"static const fmi2ValueReference {name}[{len(names)}] = {{{values}}};"

    lines += [
        array("TRAJECTORY_POSE", "TRAJECTORY", REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES),
        f"static const fmi2ValueReference TRAJECTORY_NAME = {references['TRAJECTORY']['trajectory']};",
        array("PID_REFERENCE", "PID", REFERENCE_POSE_NAMES),
        array("PID_LEGS", "PID", LEG_NAMES + LEG_RATE_NAMES),
        array("PID_FORCES", "PID", FORCE_NAMES),
        f"static const fmi2ValueReference PID_KD = {references['PID']['kd']};",
        f"#define PID_KD_VALUE {PID_SCENARIO_KD}",
        array("PLANT_FORCES", "PLANT", FORCE_NAMES),
        array("PLANT_LEGS", "PLANT", LEG_NAMES + LEG_RATE_NAMES),
        array("PLANT_STATE", "PLANT", POSE_NAMES + RATE_NAMES),
        array("NMPC_REFERENCE", "NMPC", REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES),
        array("NMPC_STATE", "NMPC", POSE_NAMES + RATE_NAMES),
        array("NMPC_FORCES", "NMPC", FORCE_NAMES),
    ]
    return "\n".join(lines) + "\n"


def _build_host(fmu_dir: Path, folder: Path) -> Path:
    (folder / "config.h").write_text(_config(fmu_dir, folder))
    host = folder / "host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [c_compiler(), "-O1", f"-I{headers}", f"-I{folder}", str(HOST_SOURCE), "-o", str(host), "-ldl", "-lm"],
        check=True,
    )
    return host


def _run_clean(*command: str) -> subprocess.CompletedProcess:
    # A clean environment: no LD_PRELOAD, PYTHONHOME or PYTHONPATH; the FMUs find Python themselves.
    environment = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": os.environ.get("HOME", "/tmp")}
    return subprocess.run(list(command), capture_output=True, text=True, env=environment, timeout=300, check=False)


@pytest.mark.skipif(c_compiler() is None, reason="needs gcc")
def test_c_host_runs_a_closed_loop_and_exits_cleanly(fmu_dir: Path, tmp_path: Path) -> None:
    result = _run_clean(str(_build_host(fmu_dir, tmp_path)))
    assert result.returncode == 0, (result.returncode, result.stdout, result.stderr[-3000:])
    assert "misuse refused 3 of 3; failures 0" in result.stdout
    print(result.stdout.strip())


@pytest.mark.skipif(c_compiler() is None, reason="needs gcc")
def test_calls_after_the_interpreter_is_gone_are_refused_not_a_crash(fmu_dir: Path, tmp_path: Path) -> None:
    # OMSimulator with a model left alive terminates it from its static destructors at exit,
    # after the FMUs' Python is finalized: PythonFMU alone crashes there (exit status 139).
    result = _run_clean(str(_build_host(fmu_dir, tmp_path)), "--leave-alive")
    assert result.returncode == 0, (result.returncode, result.stdout, result.stderr[-3000:])
    assert "misuse refused 3 of 3; failures 0" in result.stdout
    assert "at exit: 6 of 6 terminations refused" in result.stdout
    assert "fmi2Terminate: refused, the process's Python interpreter has been finalized" in result.stderr
