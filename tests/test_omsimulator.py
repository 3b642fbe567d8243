"""The FMUs in OMSimulator (OpenModelica's engine): the same numbers as the master, and a clean exit.

OMSimulator has no wheel; these tests run where it is installed (``$STEWART_FMU_OMSIMULATOR``
or ``OMSimulator`` on the PATH; a source build takes about ten minutes) and skip elsewhere.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_omsimulator_or_skip
from test_cosim import H, _scenario

from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.omsimulator_engine import omsimulator_executable, run_omsimulator
from stewart_fmu.cosim.ssp import load_scenario, swap_fmus
from stewart_fmu.cosim.ssp_archive import write_archive
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS

pytestmark = pytest.mark.skipif(omsimulator_executable() is None, reason="OMSimulator is not installed here")


@pytest.mark.parametrize(
    ("name", "platform", "seconds"),
    [
        ("circle_osc_pid", "StewartPlatform", 2.0),
        ("circle_osc_jacobi_nmpc", "StewartPlatformNative", 1.0),
        ("eight_jacobi_pid", "StewartPlatformNative3", 2.0),
    ],
)
def test_omsimulator_agrees_with_the_master_in_jacobi_order(
    tmp_path: Path, fmu_dir: Path, name: str, platform: str, seconds: float
) -> None:
    # (the FMI 3.0 plant in both: the master runs FMI 3.0 FMUs beside FMI 2.0 ones)
    scenario = load_scenario(_scenario(tmp_path, fmu_dir, name))
    swap_fmus(scenario, {"platform": fmu_dir / f"{platform}.fmu"})
    theirs = run_omsimulator_or_skip(scenario, seconds)
    ours = Master(scenario, "jacobi", progress=False).run(seconds).iloc[1:].reset_index(drop=True)
    assert list(theirs.columns) == list(ours.columns) and len(theirs) == round(seconds / H)
    compared = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
    # measured 5.7e-13 to 6.7e-12, the NMPC loop the most
    assert np.abs(theirs[compared].to_numpy() - ours[compared].to_numpy()).max() < 1e-11
    assert np.ptp(ours["platform.x"]) > 0.01


def test_a_model_left_alive_at_exit_ends_with_an_error_message_not_a_crash(tmp_path: Path, fmu_dir: Path) -> None:
    # OMSimulator's C API, as a Python program uses it: the model is never deleted, so
    # OMSimulator terminates it from its static destructors, after Python has finalized.
    archive = write_archive(load_scenario(_scenario(tmp_path, fmu_dir, "circle_osc_pid")), tmp_path / "pid.ssp")
    library = omsimulator_executable().resolve().parent.parent / "lib" / "x86_64-linux-gnu" / "libOMSimulator.so"
    if not library.is_file():
        pytest.skip(f"no libOMSimulator.so at {library}")
    program = f"""
import ctypes
oms = ctypes.CDLL({str(library)!r})
name = ctypes.c_char_p()
assert oms.oms_importFile({str(archive)!r}.encode(), ctypes.byref(name)) == 0
oms.oms_setStopTime(name.value, ctypes.c_double(0.2))
assert oms.oms_instantiate(name.value) == 0 and oms.oms_initialize(name.value) == 0
assert oms.oms_simulate(name.value) == 0
print("simulated", flush=True)
"""
    result = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False
    )
    assert result.returncode == 0, (result.returncode, result.stdout[-3000:], result.stderr[-3000:])
    assert "simulated" in result.stdout
    assert "fmi2Terminate: refused, the process's Python interpreter has been finalized" in result.stderr


def test_an_exported_archive_of_the_nmpc_tracks_in_omsimulator_as_in_our_master(tmp_path: Path, fmu_dir: Path) -> None:
    # The reference scenario as it is, nothing bound for OMSimulator's Jacobi order: the NMPC
    # finds the sample of delay, tracks as in our master's Gauss-Seidel order, and agrees with
    # our master's Jacobi order (before: millimetres off, drifting 1e-5 m apart within 2 s).
    from test_loop_delay_hosts import TOLERANCE

    from stewart_fmu.cosim.metrics import compute_metrics
    from stewart_fmu.cosim.ssp_archive import load_scenario_archive

    seconds = 2.0
    folder = _scenario(tmp_path, fmu_dir, "circle_osc_nmpc")
    archive = write_archive(load_scenario(folder), tmp_path / "circle_osc_nmpc.ssp")
    theirs = run_omsimulator(load_scenario_archive(archive), seconds)
    ours = Master(load_scenario(folder), "jacobi", progress=False).run(seconds)
    gauss_seidel = Master(load_scenario(folder), "gauss-seidel", progress=False).run(seconds)
    compared = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
    assert np.abs(theirs[compared].to_numpy() - ours[compared].iloc[1:].to_numpy()).max() < 1e-9
    rms = {
        name: compute_metrics(frame)["rms_position_error_after_1s_m"]
        for name, frame in (("oms", theirs), ("gs", gauss_seidel))
    }
    assert rms["oms"] < TOLERANCE * rms["gs"]
    assert theirs["controller.loop_delay"].iloc[-1] == 1
