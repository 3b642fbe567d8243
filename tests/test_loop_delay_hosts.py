"""The NMPC with its defaults tracks in every host as in our master's Gauss-Seidel order.

Every SSP tool and fmpy's container step in Jacobi order, which delays the loop by a sample;
the NMPC finds that from its data. Each case runs the unchanged reference scenario
``circle_osc_nmpc`` (nothing bound for the delay) and bounds its RMS position error after 1 s
by 1.25 times the Gauss-Seidel figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stewart_fmu.cosim.container import export_container
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.metrics import compute_metrics
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario
from stewart_fmu.names import FORCE_NAMES
from stewart_fmu.studies.catalogue import scenario_xml

SECONDS = 2.0
TOLERANCE = 1.25
"""How much worse than Gauss-Seidel order a host may track (the issue's target)."""


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    folder = tmp_path_factory.mktemp("hosts") / "circle_osc_nmpc"
    folder.mkdir()
    (folder / SSD_FILE).write_text(scenario_xml("circle_osc", "nmpc", str(fmu_dir), stop_time=SECONDS))
    return folder


@pytest.fixture(scope="module")
def gauss_seidel(scenario: Path) -> float:
    metrics = compute_metrics(Master(load_scenario(scenario), "gauss-seidel", progress=False).run(SECONDS))
    assert metrics["loop_delay_samples"] == 0
    return metrics["rms_position_error_after_1s_m"]


def _check(frame: pd.DataFrame, gauss_seidel: float) -> None:
    metrics = compute_metrics(frame)
    assert metrics["loop_delay_samples"] == 1 and metrics["loop_delay_switches"] == 0  # Jacobi's, from the start
    assert frame["controller.reference_lead"].iloc[-1] == 2
    assert metrics["rms_position_error_after_1s_m"] < TOLERANCE * gauss_seidel
    forces = frame[[f"controller.{name}" for name in FORCE_NAMES]].to_numpy()
    assert np.abs(forces).max() <= 20.0


def test_our_master_in_jacobi_order(scenario: Path, gauss_seidel: float) -> None:
    _check(Master(load_scenario(scenario), "jacobi", progress=False).run(SECONDS), gauss_seidel)


def test_libcosim(scenario: Path, gauss_seidel: float) -> None:
    from stewart_fmu.cosim.libcosim_engine import run_libcosim

    _check(run_libcosim(load_scenario(scenario), SECONDS, progress=False), gauss_seidel)


def test_ecos(scenario: Path, gauss_seidel: float) -> None:
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as error:
        pytest.skip(f"ecos is not available here: {error}")
    from stewart_fmu.cosim.ecos_engine import run_ecos

    _check(run_ecos(load_scenario(scenario), SECONDS, progress=False), gauss_seidel)


def test_the_exported_fmu_validates_and_tracks_in_fmpy_as_it_is(
    scenario: Path, gauss_seidel: float, tmp_path: Path
) -> None:
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    container = export_container(scenario, tmp_path / "circle_osc_nmpc.fmu")
    assert validate_fmu(str(container)) == []
    result = simulate_fmu(str(container), stop_time=SECONDS, output_interval=0.01)  # validates, too
    frame = pd.DataFrame({name: result[name] for name in result.dtype.names})
    assert np.isclose(frame["time"].iloc[-1], SECONDS)
    _check(frame, gauss_seidel)
