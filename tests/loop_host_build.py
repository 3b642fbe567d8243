"""The C loop host (``c_host/loop_host.c``) built against the native twins: for the tests and ``make bench``.

The host steps Trajectory, a controller and the plant, all native, in our master's Gauss-Seidel
order, and prints each step's forces and pose; no Python runs in its process.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import fmpy
from fmpy import read_model_description

from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    NATIVE_TWINS,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)
from stewart_fmu.native.build import VARIANTS

LOOP_HOST = Path(__file__).parent / "c_host" / "loop_host.c"


def _wiring(fmu_dir: Path, suffix: str, controller: str) -> str:
    """``loop_wiring.h``: the value references the C host connects, from the twins' model descriptions."""
    references = {
        fmu: {
            v.name: v.valueReference for v in read_model_description(str(fmu_dir / f"{fmu}{suffix}.fmu")).modelVariables
        }
        for fmu in NATIVE_TWINS
    }
    trajectory, control, plant = (references[name] for name in ("Trajectory", controller, "StewartPlatform"))
    nmpc = controller == "NMPC"
    reference = REFERENCE_POSE_NAMES + (REFERENCE_RATE_NAMES if nmpc else ())
    measured = (POSE_NAMES + RATE_NAMES) if nmpc else (LEG_NAMES + LEG_RATE_NAMES)

    def table(name: str, variables: dict[str, int], names: tuple[str, ...]) -> str:
        return f"static const unsigned {name}[{len(names)}] = {{{', '.join(str(variables[n]) for n in names)}}};"

    setting = [] if nmpc else [f"static const unsigned SETTING = {control['kd']};", "#define SETTING_VALUE 25.0"]
    return "\n".join(
        [
            f"#define N_REFERENCE {len(reference)}",
            f"#define N_MEASURED {len(measured)}",
            table("REFERENCE_OUT", trajectory, reference),
            table("REFERENCE_IN", control, reference),
            table("MEASURED_OUT", plant, measured),
            table("MEASURED_IN", control, measured),
            table("FORCES_OUT", control, FORCE_NAMES),
            table("FORCES_IN", plant, FORCE_NAMES),
            table("POSE_OUT", plant, POSE_NAMES),
            *setting,  # (kd: the PID scenarios' binding)
            f"#define TRAJECTORY_NUMBER {trajectory['trajectory_number']}",
            "",
        ]
    )


def build_loop_host(
    tmp_path: Path, fmu_dir: Path, version: int, windows: bool, controller: str = "PID"
) -> tuple[Path, list[str]]:
    """Build the C loop host for FMI ``version`` and unpack the twins it loads.

    Parameters
    ----------
    tmp_path
        Folder for the host, its wiring header and the unpacked FMUs.
    fmu_dir
        Folder of the built FMUs (``make fmus``).
    version
        2 or 3: the twins ``<FMU>Native.fmu`` or ``<FMU>Native3.fmu``.
    windows
        Build a win64 program with mingw-w64 (run it under wine) instead of a Linux one.
    controller
        ``"PID"`` or ``"NMPC"``.

    Returns
    -------
    tuple[Path, list[str]]
        The host's path, and its arguments but the last two (the trajectory's number, the steps).
    """
    suffix = "Native" if version == 2 else "Native3"
    (tmp_path / "loop_wiring.h").write_text(_wiring(fmu_dir, suffix, controller))
    headers = Path(fmpy.__file__).parent / "c-code"
    compiler = "x86_64-w64-mingw32-gcc" if windows else "gcc"
    host = tmp_path / ("loop_host.exe" if windows else "loop_host")
    flags = ["-O1", "-std=c99", "-Wall", "-Werror", f"-DFMI_VERSION={version}", f"-I{headers}", f"-I{tmp_path}"]
    libraries = [] if windows else ["-ldl", "-lm"]
    subprocess.run([compiler, *flags, str(LOOP_HOST), "-o", str(host), *libraries], check=True)
    arguments = []
    for name in ("Trajectory", controller, "StewartPlatform"):
        fmu = fmu_dir / f"{name}{suffix}.fmu"
        folder = Path(fmpy.extract(str(fmu), unzipdir=str(tmp_path / fmu.stem)))
        variant = VARIANTS[fmu.stem]
        binary = f"{variant.windows_platform}/{fmu.stem}.dll" if windows else f"{variant.platform}/{fmu.stem}.so"
        arguments += [str(folder / "binaries" / binary), read_model_description(str(fmu)).guid]
    return host, arguments
