"""The C file that compiles CasADi's generated functions a second time, for processors with AVX.

CasADi's generated C is long straight-line scalar arithmetic. gcc compiles it for AVX (VEX
encoding; no fused multiply-add, which AVX alone does not have) into code that runs about a fifth
faster and gives the same bits. A model cannot assume its host's processor has AVX, so the FMU
carries both: the generated C as it is, and ``<stem>_avx.c``, which includes it under ``#pragma GCC
target("avx")`` with every name it exports and its internal prefix renamed. The C that calls the
functions picks one copy when it starts (``generated_avx.h``).
"""

from __future__ import annotations

import re
from pathlib import Path

from stewart_fmu.model.compiled import compile_cached

HEADER = "generated_avx.h"
"""The hand-written header that says where the copy exists and how the processor is asked."""
FLAGS = ("-O2", "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=", "-c")
"""How the copy is compiled (-O2: a tenth faster than -O1 for AVX code; its names stay in its library)."""
_EXPORTED = re.compile(r"^CASADI_SYMBOL_EXPORT [^(]*?\b(\w+)\(", re.MULTILINE)


def avx_name(name: str, prefix: str) -> str:
    """The AVX copy's name of the generated ``name`` (``nmpc_stage`` -> ``nmpc_avx_stage`` for prefix ``nmpc_``)."""
    if not name.startswith(prefix):
        raise ValueError(f"the generated function {name} does not start with {prefix}")
    return f"{prefix}avx_{name[len(prefix) :]}"


def avx_copy_name(generated: Path) -> str:
    """The file name of the AVX copy of the generated C file ``generated``."""
    return f"{generated.stem}_avx.c"


def write_avx_copy(generated: Path, prefix: str) -> Path:
    """Write the AVX copy of ``generated`` (CasADi's C) beside it; its path.

    Every exported name (each starts with ``prefix``) is renamed by :func:`avx_name`, and the
    internal helpers get the prefix ``<stem>_avx_``, so the two copies link into one library.
    """
    names = sorted(set(_EXPORTED.findall(generated.read_text())))
    if not names:
        raise ValueError(f"{generated.name} exports no function")
    renames = [f"#define {name} {avx_name(name, prefix)}" for name in names]
    lines = [
        f"/* {generated.name} once more, compiled for processors with AVX ({HEADER}). Written by the build. */",
        f'#include "{HEADER}"',
        "#if GENERATED_AVX_COPY",
        "#include <math.h> /* (before the pragma: the C library's headers stay as they are) */",
        '#pragma GCC target("avx")',
        "#define CASADI_CODEGEN_PREFIX",
        f"#define CODEGEN_PREFIX {generated.stem}_avx_",
        *renames,
        f'#include "{generated.name}"',
        "#endif",
        "",
    ]
    path = generated.with_name(avx_copy_name(generated))
    path.write_text("\n".join(lines))
    return path


def compiled_avx_copy(compiler: str, generated: Path, cache_dir: Path, position_independent: bool = True) -> Path:
    """The AVX copy of ``generated`` (written beside it with :data:`HEADER`) compiled to a cached object.

    The NMPC FMU's library and the real-time iteration's (:mod:`stewart_fmu.native.nmpc_rti`)
    share the object: its key is the copy, the C it includes and the flags. Raises
    :class:`~stewart_fmu.model.compiled.CompileError`.
    """
    copy = generated.with_name(avx_copy_name(generated))
    flags = [FLAGS[0], *(["-fPIC"] if position_independent else []), *FLAGS[1:]]
    stem = f"{copy.stem}_{Path(compiler).name}"
    return compile_cached(compiler, flags, copy, cache_dir, stem, ".o", headers=[generated, copy.with_name(HEADER)])[0]
