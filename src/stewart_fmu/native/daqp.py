"""DAQP's C sources, for native code that solves the NMPC's QPs as the Python NMPC does.

CasADi generates C for its DAQP QP solver (``ca.conic(..., "daqp", ...)``); that code calls
DAQP's C API. CasADi's wheel carries DAQP's headers and a compiled library, not its sources,
which are in DAQP's source distribution on the package index. They are fetched once with pip,
checked against the headers CasADi was built with (the same release gives the same
iterations, so the same numbers as the Python NMPC) and kept in the cache.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import casadi as ca

from stewart_fmu.model.compiled import CACHE_DIR

DAQP_VERSION = "0.5.1"
"""The DAQP release whose headers CasADi's wheel carries."""
MAX_ARCHIVE_BYTES = 5 * 2**20
"""Largest source archive accepted from pip (DAQP 0.5.1's is 130 kB)."""
MAX_FILE_BYTES = 2**20
"""Largest C file or header taken from it."""
MAX_MEMBERS = 10_000
"""Most entries read from it (0.5.1's has 37): a small archive may list millions, each kept in memory."""
FETCH_TIMEOUT_S = 300.0
"""How long pip may take to fetch the archive."""


class DaqpUnavailableError(RuntimeError):
    """DAQP's sources cannot be had here (no package index, or another release than CasADi's)."""


@dataclass(frozen=True)
class DaqpSources:
    """DAQP's sources as kept in the cache: ``include/daqp/*.h`` and ``src/*.c``."""

    root: Path

    @property
    def include(self) -> Path:
        """The folder to put on the include path (``#include <daqp/api.h>``, as CasADi's code has it)."""
        return self.root / "include"

    @property
    def sources(self) -> list[Path]:
        """DAQP's C files."""
        return sorted((self.root / "src").glob("*.c"))

    @property
    def include_folders(self) -> list[Path]:
        """The include folders of code that calls DAQP (CasADi's has ``<daqp/api.h>``, DAQP's own ``"api.h"``)."""
        return [self.include, self.include / "daqp"]

    def compiler_flags(self) -> list[str]:
        """Compiler arguments that build DAQP into a library with code that calls it."""
        return [*(f"-I{folder}" for folder in self.include_folders), *(str(source) for source in self.sources)]


def casadi_daqp_headers() -> Path:
    """The DAQP headers in CasADi's wheel (those its DAQP plugin was built with)."""
    return Path(ca.__file__).resolve().parent / "include" / "daqp"


def check_headers(headers: Path) -> list[str]:
    """The headers of ``headers`` that CasADi's wheel also has, each checked to be the same file.

    Raises
    ------
    DaqpUnavailableError
        A header differs (CasADi carries another DAQP release than :data:`DAQP_VERSION`) or
        none is shared.

    """
    reference = casadi_daqp_headers()
    shared = sorted(p.name for p in headers.glob("*.h") if (reference / p.name).is_file())
    differing = [name for name in shared if (headers / name).read_bytes() != (reference / name).read_bytes()]
    if differing or not shared:
        raise DaqpUnavailableError(
            f"CasADi's DAQP headers ({reference}) are not DAQP {DAQP_VERSION}'s: "
            + (f"{', '.join(differing)} differ" if differing else "no header in common")
        )
    return shared


def _fetch_archive(folder: Path) -> Path:
    """DAQP's source archive, downloaded by pip into ``folder``."""
    command = [sys.executable, "-m", "pip", "download", f"daqp=={DAQP_VERSION}"]
    command += ["--no-binary", ":all:", "--no-deps", "--quiet", "--dest", str(folder)]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=FETCH_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired as error:
        message = f"pip did not fetch DAQP {DAQP_VERSION}'s sources in {FETCH_TIMEOUT_S:g} s"
        raise DaqpUnavailableError(message) from error
    archives = list(folder.glob("daqp-*.tar.gz"))
    if result.returncode != 0 or len(archives) != 1:
        said = (result.stderr.strip().splitlines() or ["no archive"])[-1]
        raise DaqpUnavailableError(f"pip could not fetch DAQP {DAQP_VERSION}'s sources: {said}")
    if archives[0].stat().st_size > MAX_ARCHIVE_BYTES:
        raise DaqpUnavailableError(f"DAQP's source archive is over {MAX_ARCHIVE_BYTES} bytes: refused")
    return archives[0]


def _unpack_c_sources(archive: Path, staged: Path) -> None:
    """``csrc/include/*.h`` and ``csrc/src/*.c`` of the archive into ``staged`` (nothing else is read)."""
    (staged / "include" / "daqp").mkdir(parents=True, exist_ok=True)
    (staged / "src").mkdir(exist_ok=True)
    with tarfile.open(archive) as tar:
        for count, member in enumerate(tar, start=1):
            if count > MAX_MEMBERS:
                raise DaqpUnavailableError(f"DAQP's source archive has over {MAX_MEMBERS} entries: refused")
            parts = PurePosixPath(member.name).parts
            if len(parts) != 4 or parts[1] != "csrc" or not member.isfile():
                continue
            folder, name = parts[2], parts[3]
            wanted = (folder == "include" and name.endswith(".h")) or (folder == "src" and name.endswith(".c"))
            if not wanted:
                continue
            if member.size > MAX_FILE_BYTES:
                raise DaqpUnavailableError(f"{member.name} in DAQP's source archive is over {MAX_FILE_BYTES} bytes")
            extracted = tar.extractfile(member)
            if extracted is None:
                continue
            destination = staged / "include" / "daqp" if folder == "include" else staged / "src"
            (destination / name).write_bytes(extracted.read(MAX_FILE_BYTES + 1))


def daqp_sources(cache_dir: Path = CACHE_DIR) -> DaqpSources:
    """DAQP's sources from the cache, fetched and checked first if they are not there.

    Safe when two builds fetch at once: each unpacks into a folder of its own in the cache and
    renames it into place; the one that loses the race keeps the winner's copy.

    Raises
    ------
    DaqpUnavailableError
        They cannot be fetched, or they are not the release CasADi carries.

    """
    target = cache_dir / f"daqp-{DAQP_VERSION}"
    if (target / "src").is_dir():
        return DaqpSources(target)
    cache_dir.mkdir(parents=True, exist_ok=True)
    staged = Path(tempfile.mkdtemp(prefix=f".daqp-{DAQP_VERSION}-", dir=cache_dir))
    try:
        with tempfile.TemporaryDirectory(prefix="stewart_fmu_daqp_") as download:
            _unpack_c_sources(_fetch_archive(Path(download)), staged)
        check_headers(staged / "include" / "daqp")
        if not list((staged / "src").glob("*.c")):
            raise DaqpUnavailableError(f"DAQP {DAQP_VERSION}'s source archive has no C file under csrc/src")
        try:
            os.rename(staged, target)
        except OSError:
            if not (target / "src").is_dir():
                raise
    finally:
        shutil.rmtree(staged, ignore_errors=True)
    return DaqpSources(target)
