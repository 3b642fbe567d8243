"""Unpacking ZIP archives (``.ssp`` files, FMUs) within bounds: their total size and compression ratio.

A small archive can unpack to gigabytes (a "ZIP bomb"); each archive is checked from its
directory before anything is read from it, and the bytes written are counted again while they
are unpacked (a directory can lie), so nothing beyond the bounds reaches the disk.
"""

from __future__ import annotations

import os
import shutil
import zipfile
import zlib
from pathlib import Path

from stewart_fmu.cosim.ssp import ScenarioError

MAX_UNPACKED_BYTES = int(os.environ.get("STEWART_FMU_MAX_UNPACKED_MB", "1024")) * 2**20
"""Most bytes one archive may unpack to (``STEWART_FMU_MAX_UNPACKED_MB``, default 1024 MiB).

The project's FMUs unpack to 1 to 3 MiB, an archive of a scenario to less than 10 MiB."""
MAX_RATIO = 100.0
"""Most an archive's contents may be compressed (unpacked bytes per archived byte) beyond ..."""
RATIO_FREE_BYTES = 64 * 2**20
"""... this many unpacked bytes (FMUs compress about 3:1)."""
_CHUNK = 2**20


class ArchiveError(ScenarioError):
    """An archive that is not a ZIP file, is corrupt, or unpacks beyond the bounds."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.reason = reason


def check_archive(path: Path) -> list[zipfile.ZipInfo]:
    """The members of the ZIP archive ``path``, once its directory is within the bounds (else ArchiveError)."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as error:
        raise ArchiveError(path, f"not a readable ZIP archive ({error})") from None
    unpacked = sum(member.file_size for member in members)
    packed = sum(member.compress_size for member in members)
    limit = MAX_UNPACKED_BYTES
    if unpacked > limit:
        raise ArchiveError(
            path,
            f"unpacks to {unpacked / 2**20:.0f} MiB; allowed at most {limit / 2**20:.0f} MiB "
            "(STEWART_FMU_MAX_UNPACKED_MB)",
        )
    if unpacked > RATIO_FREE_BYTES and unpacked > MAX_RATIO * max(packed, 1):
        raise ArchiveError(
            path,
            f"its {packed / 2**20:.1f} MiB unpack to {unpacked / 2**20:.0f} MiB, a ratio of "
            f"{unpacked / max(packed, 1):.0f}; allowed at most {MAX_RATIO:g} (not a ZIP bomb)",
        )
    return members


def unpack(path: Path, destination: Path, skip: tuple[str, ...] = ()) -> None:
    """Unpack the archive ``path`` into the folder ``destination`` (made), within the bounds.

    Member names are made safe as :meth:`zipfile.ZipFile.extract` makes them (no absolute
    paths, no ``..``). Members under a top-level folder named in ``skip`` are left packed. On
    any failure (a bound, a bad CRC, a full disk) what was unpacked is removed and
    :class:`ArchiveError` names the archive.
    """
    members = check_archive(path)
    declared = sum(member.file_size for member in members)
    written = 0
    destination.mkdir(parents=True, exist_ok=True)
    try:
        with zipfile.ZipFile(path) as archive:
            for member in members:
                name = _safe_name(member.filename)
                if name.parts[0] in skip:
                    continue
                target = destination / name
                if member.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(member) as source, open(target, "wb") as sink:
                    while chunk := source.read(_CHUNK):
                        written += len(chunk)
                        if written > declared:
                            raise ArchiveError(path, "unpacks to more than its directory says; refused")
                        sink.write(chunk)
    except ArchiveError:
        shutil.rmtree(destination, ignore_errors=True)
        raise
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, NotImplementedError) as error:
        shutil.rmtree(destination, ignore_errors=True)
        raise ArchiveError(path, f"cannot unpack it ({error})") from None


def _safe_name(name: str) -> Path:
    """A member name as a relative path inside the destination (what zipfile's extract makes of it)."""
    parts = [part for part in name.replace("\\", "/").split("/") if part not in ("", ".", "..")]
    if not parts:
        raise ValueError(f"archive member {name!r} has no file name")
    return Path(*parts)
