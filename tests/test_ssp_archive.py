"""`stewart-fmu export-ssp`: one archive that the project's master, libcosim and ecos open as it is."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import NAMESPACES, SSD_FILE, load_scenario, swap_fmus
from stewart_fmu.cosim.ssp_archive import OMS_NAMESPACE, export_ssp, load_scenario_archive
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS
from stewart_fmu.studies.robustness import robustness_xml

NAME = "circle_jacobi_nmpc"
SECONDS = 0.5


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> tuple[Path, Path]:
    """The Jacobi-order NMPC scenario as a folder (FMUs from the test build) and as its archive."""
    folder = tmp_path_factory.mktemp("scenario") / NAME
    folder.mkdir()
    (folder / SSD_FILE).write_text(robustness_xml(NAME, str(fmu_dir)))
    return folder, export_ssp(folder, folder.parent / f"{NAME}.ssp")


def _compared(frame):
    return frame[[c for c in frame.columns if c not in WALL_TIME_COLUMNS]].to_numpy()


def test_the_archive_holds_the_ssd_its_fmus_and_the_other_tools_annotations(archive: tuple[Path, Path]) -> None:
    _, path = archive
    with zipfile.ZipFile(path) as ssp:
        names = set(ssp.namelist())
        root = ElementTree.fromstring(ssp.read(SSD_FILE))
    assert names == {SSD_FILE, "resources/Trajectory.fmu", "resources/NMPC.fmu", "resources/StewartPlatform.fmu"}
    sources = {c.get("name"): c.get("source") for c in root.iter(f"{{{NAMESPACES['ssd']}}}Component")}
    assert sources == {
        "trajectory": "resources/Trajectory.fmu",
        "controller": "resources/NMPC.fmu",
        "platform": "resources/StewartPlatform.fmu",
    }
    master = root.find(f".//{{{OMS_NAMESPACE}}}FixedStepMaster")
    assert master is not None and float(master.get("stepSize")) == 0.01
    numbers = [p for p in root.iter(f"{{{NAMESPACES['ssv']}}}Parameter") if p.get("name") == "trajectory_number"]
    assert [p[0].get("value") for p in numbers] == ["1"]  # circle, for hosts that drop String bindings


def test_the_master_runs_the_archive_as_it_runs_the_folder(archive: tuple[Path, Path]) -> None:
    folder, path = archive
    scenario = load_scenario_archive(path)
    assert scenario.algorithm == "jacobi"  # the step order it is meant for came along
    from_archive = Master(scenario, progress=False).run(SECONDS)
    from_folder = Master(load_scenario(folder), progress=False).run(SECONDS)
    assert np.array_equal(_compared(from_archive), _compared(from_folder))


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_other_engines_open_the_archive_unchanged_and_agree_with_the_master(
    archive: tuple[Path, Path], engine: str
) -> None:
    folder, path = archive
    if engine == "ecos":
        try:
            import ecospy  # noqa: F401
        except (ImportError, OSError) as error:
            pytest.skip(f"ecos is not available here: {error}")
        from stewart_fmu.cosim.ecos_engine import run_ecos as run
    else:
        from stewart_fmu.cosim.libcosim_engine import run_libcosim as run
    # The engine is handed the archive itself, not the unpacked folder.
    scenario = dataclasses.replace(load_scenario_archive(path), folder=path)
    theirs = run(scenario, SECONDS, progress=False)
    ours = Master(load_scenario(folder), "jacobi", progress=False).run(SECONDS).iloc[1:].reset_index(drop=True)
    assert list(theirs.columns) == list(ours.columns)
    assert np.abs(_compared(theirs) - _compared(ours)).max() < 1e-9
    assert np.ptp(ours["platform.x"]) > 0.005


def test_export_ssp_of_a_scenario_whose_fmu_is_missing_fails_in_one_line(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / SSD_FILE).write_text(robustness_xml(NAME, str(tmp_path / "no_fmus")))
    assert main(["export-ssp", str(folder), "--out", str(tmp_path / "broken.ssp")]) != 0
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "FMU not found" in error
    assert not (tmp_path / "broken.ssp").exists()


def test_export_ssp_packs_a_swapped_fmu_and_the_archive_runs_as_the_swapped_folder(
    archive: tuple[Path, Path], fmu_dir: Path, tmp_path: Path
) -> None:
    native = fmu_dir / "StewartPlatformNative.fmu"
    if not native.exists():
        pytest.skip("the native plant needs gcc")
    folder, _ = archive
    out = tmp_path / "native.ssp"
    assert main(["export-ssp", str(folder), "--out", str(out), "--fmu", f"platform={native}"]) == 0
    with zipfile.ZipFile(out) as ssp:
        assert "resources/StewartPlatformNative.fmu" in ssp.namelist()
        assert "resources/StewartPlatform.fmu" not in ssp.namelist()
    scenario = load_scenario_archive(out)
    assert scenario.component("platform").source.name == "StewartPlatformNative.fmu"
    swapped = load_scenario(folder)
    swap_fmus(swapped, {"platform": native})
    from_archive = Master(scenario, progress=False).run(SECONDS)
    assert np.array_equal(_compared(from_archive), _compared(Master(swapped, progress=False).run(SECONDS)))
