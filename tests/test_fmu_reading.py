"""Reading an FMU to run it: its description kept while the file is the same; what no instance reads left packed."""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

import pytest

from stewart_fmu.cosim.components import read_description
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.unpacking import ArchiveError, unpack

DESCRIPTION = "modelDescription.xml"


def _rewritten(fmu: Path, folder: Path, change: tuple[str, str]) -> Path:
    """A copy of ``fmu`` in ``folder`` whose model description has ``change[0]`` replaced by ``change[1]``."""
    copy = folder / "rewritten.fmu"
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as target:
        for member in source.infolist():
            data = source.read(member)
            if member.filename == DESCRIPTION:
                text = data.decode("utf-8")
                assert change[0] in text
                data = text.replace(change[0], change[1], 1).encode("utf-8")
            target.writestr(member, data)
    return copy


def test_an_fmu_rebuilt_in_place_is_read_again(tmp_path: Path, fmu_dir: Path) -> None:
    fmu = tmp_path / "Trajectory.fmu"
    shutil.copy(fmu_dir / "TrajectoryNative.fmu", fmu)
    first = read_description(fmu)
    assert read_description(fmu) is first  # the same file: read once
    name = first.modelName
    rebuilt = _rewritten(fmu, tmp_path, (f'modelName="{name}"', f'modelName="{name}Rebuilt"'))
    os.replace(rebuilt, fmu)  # (as a build writes it: a new file under the old name)
    assert read_description(fmu).modelName == f"{name}Rebuilt"


def test_an_fmu_overwritten_with_junk_after_it_was_read_is_refused(tmp_path: Path, fmu_dir: Path) -> None:
    fmu = tmp_path / "Trajectory.fmu"
    shutil.copy(fmu_dir / "TrajectoryNative.fmu", fmu)
    assert read_description(fmu).fmiVersion == "2.0"
    fmu.write_bytes(b"not a zip archive")  # in place: the same inode, another size
    with pytest.raises(ArchiveError, match="not a readable ZIP archive"):
        read_description(fmu)
    fmu.unlink()
    with pytest.raises(ArchiveError, match=str(fmu)):
        read_description(fmu)


def test_a_host_leaves_an_fmus_sources_packed_and_runs_it(fmu_dir: Path) -> None:
    fmu = fmu_dir / "TrajectoryNative.fmu"
    with zipfile.ZipFile(fmu) as archive:
        assert any(name.startswith("sources/") for name in archive.namelist())
    host = FmuHost(fmu, "reading")
    try:
        unpacked = Path(host.unzip_dir)
        assert not (unpacked / "sources").exists() and (unpacked / DESCRIPTION).is_file()
        host.initialize(0.0, 1.0)
        host.slave.doStep(0.0, 0.01)
        assert all(abs(value) < 1.0 for value in host.get("x_ref", "y_ref"))  # m
    finally:
        host.close()
        shutil.rmtree(host.unzip_dir, ignore_errors=True)


def test_only_a_top_level_folder_named_is_left_packed(tmp_path: Path) -> None:
    archive = tmp_path / "a.zip"
    names = ["sources/model.c", "sources.txt", "resources/sources/kept.txt", "binaries/linux64/a.so"]
    with zipfile.ZipFile(archive, "w") as target:
        for name in names:
            target.writestr(name, name)
    unpack(archive, tmp_path / "out", skip=("sources",))
    unpacked = sorted(str(p.relative_to(tmp_path / "out")) for p in (tmp_path / "out").rglob("*") if p.is_file())
    assert unpacked == sorted(names[1:])
