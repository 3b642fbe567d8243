"""Compiled CasADi functions: C generated once, compiled with gcc, cached by content.

The plant's step runs about 6 times faster compiled than in CasADi's SX virtual machine
(`make bench`). gcc -O1 builds code as fast as -O3 in far less time (about 2 s for the plant
step, 30 s for the NMPC's functions), so the library is built once per content hash and
reused; when it cannot be built or loaded, the caller falls back to the uncompiled function.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from stewart_fmu.files import atomic_path

CACHE_DIR = Path(os.environ.get("STEWART_FMU_CACHE", Path.home() / ".cache" / "stewart-fmu"))
"""The project's cache: compiled libraries, unpacked SSP archives (set STEWART_FMU_CACHE to move it)."""


def c_compiler() -> str | None:
    """Path of the C compiler (gcc, else cc), or None."""
    return shutil.which("gcc") or shutil.which("cc")


class CompileError(RuntimeError):
    """The C compiler failed; the message holds the start of what it printed."""


def compile_cached(
    compiler: str,
    flags: Sequence[str],
    source: Path,
    cache_dir: Path,
    stem: str,
    suffix: str,
    also: Sequence[Path] = (),
    headers: Sequence[Path] = (),
) -> tuple[Path, bool]:
    """``compiler flags source also -o cache_dir/<stem>_<hash><suffix>`` unless there already.

    The hash covers the flags and the content of ``source``, of the other inputs ``also`` (more
    C files, object files) and of the ``headers`` they include.

    Returns the file and whether it was compiled now. The output is written under a
    temporary name and renamed into place, so that a concurrent build never loads half a
    file. Raises :class:`CompileError`.
    """
    contents = [path.read_bytes() for path in (source, *also, *headers)]
    digest = hashlib.sha256(b"\0".join([*contents, *(flag.encode() for flag in flags)])).hexdigest()[:16]
    target = cache_dir / f"{stem}_{digest}{suffix}"
    if target.exists():
        return target, False
    with atomic_path(target) as partial:  # a unique name: concurrent builds do not share it
        result = subprocess.run(
            [compiler, *flags, str(source), *(str(path) for path in also), "-o", str(partial)],
            capture_output=True,
            text=True,
            check=False,
        )
        if result.returncode != 0:
            raise CompileError(f"{Path(compiler).name} failed: {result.stderr.strip()[:500]}")
    return target, True


OBJECT_FLAGS = ("-O1", "-fPIC", "-c")
"""How generated C is compiled to an object (the cache key of the object, shared by every library that links it)."""


def compile_object(compiler: str, source: Path, cache_dir: Path, include: Sequence[Path] = ()) -> Path:
    """``source`` (generated C) compiled to a cached object ``<stem>_<hash>.o`` (raises :class:`CompileError`).

    One object serves every library built from the same generated C: the NMPC's functions
    take gcc about a minute, so the NMPC FMU's library and the native real-time iteration
    (:mod:`stewart_fmu.native.nmpc_rti`) compile them once between them.
    """
    flags = [*OBJECT_FLAGS, *(f"-I{folder}" for folder in include)]
    return compile_cached(compiler, flags, source, cache_dir, source.stem, ".o")[0]


def generate_c(functions: Sequence[ca.Function], folder: Path, name: str, header: bool = False) -> Path:
    """Write CasADi's C of ``functions`` to ``folder/<name>.c`` (and ``.h`` with ``header``); the C file.

    The C file is the same with or without the header, so its object is shared.
    """
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": header})
    for item in functions:
        generator.add(item)
    generator.generate(f"{folder}/")
    return folder / f"{name}.c"


def compile_function(
    function: ca.Function | Sequence[ca.Function],
    cache_dir: Path,
    name: str | None = None,
    flags: Sequence[str] = (),
    include: Sequence[Path] = (),
) -> tuple[Path | None, str]:
    """Generate C for ``function`` (or several) and compile it into ``cache_dir`` (reused when present).

    Parameters
    ----------
    function : casadi.Function or sequence of them
        What goes into the library; each keeps its name.
    cache_dir : Path
        Where objects and libraries are kept, named by the hash of what they are made of.
    name : str, optional
        Library name (default: the name of the first function).
    flags : sequence of str
        More arguments of the link (other sources, with their ``-O`` and include folders).
    include : sequence of Path
        Folders of the headers the generated C includes (a QP solver's).

    Returns
    -------
    (path, message)
        The shared library, or None with the reason it could not be built.

    """
    compiler = c_compiler()
    if compiler is None:
        return None, "no C compiler (gcc) found"
    functions = [function] if isinstance(function, ca.Function) else list(function)
    name = name or functions[0].name()
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_codegen_") as temp:
        source = generate_c(functions, Path(temp), name)
        try:
            model = compile_object(compiler, source, cache_dir, include)
            library, built = compile_cached(compiler, ["-shared", "-fPIC", *flags], model, cache_dir, name, ".so")
        except CompileError as error:
            return None, str(error)
    return library, f"{'compiled' if built else 'reused'} {library}"


def load_compiled(name: str, library: Path) -> ca.Function:
    """Load function ``name`` from a compiled library (raises RuntimeError if it cannot)."""
    return ca.external(name, str(library))
