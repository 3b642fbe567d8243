"""`stewart-fmu init`: a working folder like the checkout's, and hints a pip user can follow."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario
from stewart_fmu.studies.working_folder import DATA_FOLDERS, data_files, init_folder
from stewart_fmu.sweep.spec import load_sweep

REPO = Path(__file__).resolve().parents[1]


def _copy_fmus(fmu_dir: Path) -> object:
    def build(folder: Path) -> None:  # the build itself is build-fmus' (tests/test_wheel.py runs init whole)
        shutil.copytree(fmu_dir, folder, ignore=shutil.ignore_patterns("*.ssp"))

    return build


def test_the_package_data_is_the_checkout_s(tmp_path: Path) -> None:
    for name in DATA_FOLDERS:
        shipped = data_files(name)
        checkout = {p.name: p.read_text(encoding="utf-8") for p in (REPO / name).iterdir() if p.is_file()}
        assert shipped == checkout, name


def test_init_writes_a_folder_every_command_runs_in(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    work = tmp_path / "work"
    written = init_folder(work, _copy_fmus(fmu_dir), say=lambda _: None)
    assert all(path.is_file() for path in written)
    for ssd in (REPO / "scenarios").rglob(SSD_FILE):  # the same scenarios as the checkout's
        assert (work / ssd.relative_to(REPO)).read_text() == ssd.read_text(), ssd
    load_scenario(work / "scenarios" / "robustness" / "circle_combined_nmpc").require_fmus()
    for sweep in (work / "sweeps").glob("*.toml"):  # every sweep finds its scenarios
        assert load_sweep(sweep).scenarios, sweep
    out = tmp_path / "out"
    command = ["run", str(work / "scenarios" / "circle_pid"), "--stop-time", "0.2", "--no-progress"]
    assert main([*command, "--out", str(out)]) == 0
    assert (out / "metrics.json").is_file()


def test_init_refuses_a_folder_that_has_scenarios_and_changes_nothing(tmp_path: Path, capsys) -> None:
    (tmp_path / "scenarios").mkdir()
    kept = tmp_path / "scenarios" / "mine.txt"
    kept.write_text("mine")
    assert main(["init", str(tmp_path)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "scenarios exists" in error[0]
    assert kept.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["scenarios"]


def test_hints_name_commands_a_pip_user_has(tmp_path: Path, capsys) -> None:
    assert main(["run", str(tmp_path / "nowhere")]) == 1
    assert "stewart-fmu init" in capsys.readouterr().err
    assert main(["write-scenarios", "--out", str(tmp_path / "scenarios")]) == 0
    captured = capsys.readouterr()
    assert f"expected in {tmp_path / 'fmus'}" in captured.out and "stewart-fmu build-fmus" in captured.err
    assert main(["run", str(tmp_path / "scenarios" / "circle_pid"), "--no-progress"]) == 1
    error = capsys.readouterr().err
    assert "stewart-fmu build-fmus" in error and "make" not in error


@pytest.mark.parametrize("fmus", ["elsewhere", "../deep/fmus"])
def test_write_scenarios_points_at_the_fmus_given(tmp_path: Path, fmu_dir: Path, fmus: str) -> None:
    target = (tmp_path / "s" / fmus).resolve()
    shutil.copytree(fmu_dir, target)
    assert main(["write-scenarios", "--out", str(tmp_path / "s" / "scenarios"), "--fmus", str(target)]) == 0
    load_scenario(tmp_path / "s" / "scenarios" / "eight_nmpc").require_fmus()
    load_scenario(tmp_path / "s" / "scenarios" / "robustness" / "eight_noise_pid").require_fmus()
