"""numpy's ziggurat tables for the native noise (``ziggurat_tables.h``), read from numpy's own library.

numpy draws normal deviates with a ziggurat whose tables (``ki_double``, ``wi_double``,
``fi_double``: 256 entries each) are compiled into ``numpy/random/lib/libnpyrandom.a``, which
numpy's wheel carries for C extensions. Computed afresh they differ in the last bits, so the
build reads numpy's with binutils (``ar``, ``objdump``, ``objcopy``, which come with gcc) and
writes them as exact hexadecimal C literals: the native Sensors and Disturbance FMUs then draw
numpy's numbers bit for bit.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

TABLES = {
    "ki_double": ("ZIGGURAT_K", np.uint64),
    "wi_double": ("ZIGGURAT_W", np.float64),
    "fi_double": ("ZIGGURAT_F", np.float64),
}
ENTRIES = 256
# numpy's ziggurat_constants.h defines these two as literals (they are immediates in its code).
TAIL = ("#define ZIGGURAT_R 3.6541528853610088", "#define ZIGGURAT_INVERSE_R 0.27366123732975828")


def numpy_random_library() -> Path:
    """Numpy's static library of distributions."""
    return Path(np.__file__).parent / "random" / "lib" / "libnpyrandom.a"


def _run(*command: str, cwd: Path) -> str:
    try:
        return subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise RuntimeError(f"reading numpy's ziggurat tables: {' '.join(command[:2])} failed ({error})") from None


def _read_tables() -> dict[str, np.ndarray]:
    library = numpy_random_library()
    if not library.is_file():
        raise RuntimeError(f"numpy's {library.name} is not at {library.parent}: the native noise needs its tables")
    with tempfile.TemporaryDirectory(prefix="stewart_numpy_") as temp:
        folder = Path(temp)
        _run("ar", "x", str(library), cwd=folder)
        for member in sorted(folder.glob("*.o")):
            symbols = {}
            for line in _run("objdump", "-t", member.name, cwd=folder).splitlines():
                fields = line.split()
                if len(fields) >= 6 and fields[-1] in TABLES and fields[-3] == ".rodata":
                    symbols[fields[-1]] = (int(fields[0], 16), int(fields[-2], 16))
            if len(symbols) == len(TABLES):
                _run("objcopy", "-O", "binary", "--only-section=.rodata", member.name, "rodata.bin", cwd=folder)
                data = (folder / "rodata.bin").read_bytes()
                return {
                    name: np.frombuffer(data[offset : offset + size], dtype=TABLES[name][1]).copy()
                    for name, (offset, size) in symbols.items()
                }
    raise RuntimeError(f"numpy's {library.name} has no ziggurat tables (ki_double, wi_double, fi_double)")


def ziggurat_tables_header() -> str:
    """``ziggurat_tables.h``: numpy's tables as C arrays (exact: integers, and doubles in hexadecimal)."""
    tables = _read_tables()
    lines = [
        "/* numpy's ziggurat tables, read from its libnpyrandom.a by stewart_fmu.native.numpy_tables: do not edit. */",
        "#ifndef ZIGGURAT_TABLES_H",
        "#define ZIGGURAT_TABLES_H",
        "#include <stdint.h>",
        *TAIL,
    ]
    for name, (macro, kind) in TABLES.items():
        values = tables[name]
        if values.shape != (ENTRIES,) or not np.all(np.isfinite(values.astype(float))):
            raise RuntimeError(f"numpy's {name} is not {ENTRIES} finite numbers")
        if kind is np.uint64:
            body = ", ".join(f"{int(v)}ull" for v in values)
            lines.append(f"static const uint64_t {macro}[{ENTRIES}] = {{{body}}};")
        else:
            body = ", ".join(float(v).hex() for v in values)
            lines.append(f"static const double {macro}[{ENTRIES}] = {{{body}}};")
    lines += ["#endif", ""]
    return "\n".join(lines)
