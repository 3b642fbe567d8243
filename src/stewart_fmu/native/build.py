"""Build the native FMUs: each PythonFMU twin's interface as an FMI 2.0 or 3.0 co-simulation FMU in C, no Python.

From the same CasADi expressions as the PythonFMU FMU (:mod:`stewart_fmu.native.twins`):
CasADi generates C for every model function; ``variables.h`` is generated from the twin's
variable table, so every name, unit, description, causality, variability, start and value
reference is the same, as is ``modelDescription.xml`` but for its identifier, GUID and
``SourceFiles``. The core (``core.c``), the FMI layers and each model (``<model>_model.c``) are
hand-written glue. Each FMU carries its sources (``sources/``) and a ``linux64`` binary that
needs only libc and libm (and a ``win64`` one where mingw-w64 is found).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import fmpy

from stewart_fmu.errors import MAX_STEP_SIZE_S
from stewart_fmu.files import atomic_path
from stewart_fmu.model.compiled import CACHE_DIR, CompileError, c_compiler, compile_cached, compile_object
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import NOMINAL_STEP_S
from stewart_fmu.model.platform import MAX_ABS_PITCH_RAD
from stewart_fmu.native.avx_copy import HEADER as AVX_HEADER
from stewart_fmu.native.avx_copy import avx_copy_name, compiled_avx_copy, write_avx_copy
from stewart_fmu.native.daqp import daqp_sources
from stewart_fmu.native.descriptions import build_description, model_description_2, model_description_3
from stewart_fmu.native.numpy_tables import ziggurat_tables_header
from stewart_fmu.native.twins import TWINS, NativeTwin

HERE = Path(__file__).resolve().parent
STRING_CAPACITY = 64
"""Characters a String variable holds, its terminating zero included (a longer one is refused)."""
WINDOWS_COMPILER = "x86_64-w64-mingw32-gcc"
"""mingw-w64's cross compiler: where it is found, the FMUs also carry a win64 binary."""
# Only the FMI functions leave the binary: two native FMUs in one process share no symbol.
HIDDEN = ["-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT="]


@dataclass(frozen=True)
class Variant:
    """One FMI version of a native twin: its identifier, FMI layer and binary folders (Linux, Windows)."""

    model_identifier: str
    twin: NativeTwin
    layer: str
    platform: str
    windows_platform: str

    @property
    def generated(self) -> str:
        """The stem of CasADi's generated C."""
        return f"{self.twin.model}_functions"

    @property
    def has_functions(self) -> bool:
        """Whether its model calls generated functions (CasADi's C, ``<model>_functions.c``)."""
        return self.twin.functions is not None

    @property
    def avx_copy(self) -> bool:
        """Whether it carries its generated C's AVX copy: where its own C calls it (includes :data:`AVX_HEADER`)."""
        return self.has_functions and any(_includes_avx_header(name) for name in self.handwritten_sources)

    @property
    def generated_files(self) -> tuple[str, ...]:
        """The C files the build writes (CasADi's, and its AVX copy where the twin has one)."""
        if not self.has_functions:
            return ()
        generated = f"{self.generated}.c"
        return (generated, avx_copy_name(Path(generated))) if self.avx_copy else (generated,)

    @property
    def handwritten_sources(self) -> tuple[str, ...]:
        """The C files beside this module that it compiles."""
        platform = ("platform.c",) if self.twin.platform else ()
        noise = ("noise.c",) if self.twin.noise else ()
        more = tuple(f"{stem}.c" for stem in self.twin.sources)
        return (self.layer, "core.c", *platform, *noise, f"{self.twin.model}_model.c", *more)

    @property
    def sources(self) -> tuple[str, ...]:
        """The C files a tool compiles (the headers beside them)."""
        return (*self.handwritten_sources, *self.generated_files)

    @property
    def headers(self) -> tuple[str, ...]:
        """The hand-written headers the sources include."""
        platform = ("platform.h",) if self.twin.platform else ()
        noise = ("noise.h",) if self.twin.noise else ()
        more = tuple(f"{stem}.h" for stem in self.twin.sources)
        avx = (AVX_HEADER,) if self.avx_copy else ()
        return ("core.h", "model.h", *platform, *noise, f"{self.twin.model}_model.h", *more, *avx)

    @property
    def fmi3(self) -> bool:
        """Whether this is the FMI 3.0 variant."""
        return self.layer.startswith("fmi3")


@functools.cache
def _includes_avx_header(name: str) -> bool:
    """Whether the C file ``name`` beside this module includes :data:`AVX_HEADER`: it then calls the copy's names."""
    return f'#include "{AVX_HEADER}"' in (HERE / name).read_text()


def _variants() -> dict[str, Variant]:
    variants = {}
    for twin in TWINS.values():
        for variant in (
            Variant(f"{twin.twin}Native", twin, "fmi2_layer.c", "linux64", "win64"),
            Variant(f"{twin.twin}Native3", twin, "fmi3_layer.c", "x86_64-linux", "x86_64-windows"),
        ):
            variants[variant.model_identifier] = variant
    return variants


VARIANTS = _variants()
"""Every native FMU by model identifier: ``<twin>Native`` (FMI 2.0) and ``<twin>Native3`` (FMI 3.0)."""
MODEL_IDENTIFIER = "StewartPlatformNative"
"""The native plant's FMI 2.0 variant (and file stem) ..."""
MODEL_IDENTIFIER_3 = "StewartPlatformNative3"
"""... and its FMI 3.0 variant."""


def _compiled_model(compiler: str, source: Path, shared: bool) -> Path:
    """The generated functions compiled to an object file, cached by the source's hash (gcc takes half a minute).

    ``shared``: the object the PythonFMU twin's library is made of (its symbols are then hidden
    by the link's version script instead).
    """
    if shared and compiler != WINDOWS_COMPILER:
        try:
            return compile_object(compiler, source, CACHE_DIR)
        except CompileError as error:
            raise RuntimeError(f"the model: {error}") from None
    position_independent = [] if compiler == WINDOWS_COMPILER else ["-fPIC"]
    stem = f"{source.stem}_hidden_{Path(compiler).name}"
    flags = ["-O2", *position_independent, *HIDDEN, "-c"]
    try:
        return compile_cached(compiler, flags, source, CACHE_DIR, stem, ".o")[0]
    except CompileError as error:
        raise RuntimeError(f"the model: {error}") from None


def _link(compiler: str, sources: Path, variant: Variant, files: list[str], library: Path) -> None:
    """Compile the C ``files`` with ``compiler`` and link them with the cached model into ``library``.

    On Linux a version script leaves only the FMI functions global (whatever an object exports).
    """
    headers = Path(fmpy.__file__).parent / "c-code"
    windows = compiler == WINDOWS_COMPILER
    # -O3: gcc vectorises the loops of DAQP's factorisations and the NMPC's condensing there (a fifth
    # fewer instructions a bounded NMPC step than -O2, the same bits; docs/benchmarks.md)
    command = [compiler, "-O3", "-shared", *([] if windows else ["-fPIC"]), *HIDDEN, f"-I{headers}", f"-I{sources}"]
    command += [str(sources / name) for name in files if name not in variant.generated_files]
    if variant.has_functions:
        command += [str(_compiled_model(compiler, sources / f"{variant.generated}.c", variant.twin.shared_object))]
    if variant.avx_copy:
        generated = sources / f"{variant.generated}.c"
        try:
            command += [str(compiled_avx_copy(compiler, generated, CACHE_DIR, position_independent=not windows))]
        except CompileError as error:
            raise RuntimeError(f"the model's AVX copy: {error}") from None
    if not windows:
        script = library.parent / "exports.map"
        script.parent.mkdir(parents=True, exist_ok=True)
        script.write_text("{ global: fmi2*; fmi3*; local: *; };\n")
        command += [f"-Wl,--version-script={script}"]
    command += ["-o", str(library), "-lm"]
    library.parent.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{compiler} failed: {result.stderr.strip()}")


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_number(value: float) -> str:
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(float(value))


def _type(start: object) -> str:
    if isinstance(start, bool):
        return "TYPE_BOOLEAN"
    if isinstance(start, int):
        return "TYPE_INTEGER"
    return "TYPE_STRING" if isinstance(start, str) else "TYPE_REAL"


def _ranges(twin: NativeTwin) -> dict[str, dict]:
    """Each declared parameter's range metadata (low, high, low_open), by name."""
    ranges = {}
    for declared in twin.declared:
        ranges.update({spec.name: spec.metadata for spec in dataclasses.fields(declared)})
    return ranges


def variables_header(guid: str, variant: Variant) -> str:
    """``variables.h``: the variable table by value reference, and the indices the model needs."""
    twin = variant.twin
    variables = list(twin.slave.VARIABLES)
    names = [v.name for v in variables]
    parameters = PlatformParameters.names() if twin.platform else []
    ranges = _ranges(twin)
    rows, slots = [], 0
    for variable in variables:
        kind = _type(variable.start)
        meta = ranges.get(variable.name, {})
        low = meta.get("low", -math.inf if variable.low is None else variable.low)
        high = meta.get("high", math.inf if variable.high is None else variable.high)
        index = parameters.index(variable.name) if variable.name in parameters else -1
        start, text, slot = (0.0, variable.start, slots) if kind == "TYPE_STRING" else (float(variable.start), "", -1)
        slots += kind == "TYPE_STRING"
        rows.append(
            f"    {{{_c_string(variable.name)}, {kind}, CAUSALITY_{variable.causality.upper()}, "
            f"{int(variable.tunable)}, {_c_number(start)}, {_c_number(low)}, {_c_number(high)}, "
            f"{int(meta.get('low_open', False))}, {_c_string(variable.unit)}, {index}, {slot}, {_c_string(text)}}},"
        )
    platform = []
    if twin.platform:
        defaults = ", ".join(_c_number(value) for value in PlatformParameters().to_vector())
        platform = [
            f"#define N_PARAMS {len(parameters)}",
            f"static const double DEFAULT_PARAMS[N_PARAMS] = {{{defaults}}};",
        ]
    lines = [
        "/* Generated by stewart_fmu.native.build from the PythonFMU twin's variable table: do not edit. */",
        "#ifndef NATIVE_VARIABLES_H",
        "#define NATIVE_VARIABLES_H",
        "#include <math.h>",
        f"#define MODEL_GUID {_c_string(guid)}",
        f"#define MODEL_IDENTIFIER_TEXT {_c_string(variant.model_identifier)}",
        f"#define CORE_NAME {_c_string(twin.core_name)}",
        f"#define N_VARIABLES {len(variables)}",
        f"#define N_STRING_SLOTS {max(slots, 1)}",
        f"#define STRING_CAPACITY {STRING_CAPACITY}",
        f"#define PROVIDES_DIRECTIONAL_DERIVATIVES {int(twin.derivatives)}",
        f"#define MODEL_OWNS_MEMORY {int(twin.owns_memory)}",
        f"#define TUNABLE_PARAMETERS {int(any(v.tunable for v in variables if v.causality == 'parameter'))}",
        f"#define MAX_ABS_PITCH {MAX_ABS_PITCH_RAD!r}",
        f"#define MAX_STEP_SIZE {float(MAX_STEP_SIZE_S)!r}",
        f"#define NOMINAL_STEP {NOMINAL_STEP_S!r}",
        "enum { TYPE_REAL, TYPE_BOOLEAN, TYPE_INTEGER, TYPE_STRING, TYPE_FLOAT32 };",
        "enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT };",
        *(f"#define {key} {value}" for key, value in twin.indices(names).items()),
        "typedef struct {",
        "    const char *name;",
        "    int type, causality, tunable;",
        "    double start, low, high;",
        "    int low_open;",
        "    const char *unit;",
        "    int parameter_index; /* in the platform's parameter vector, -1 for none */",
        "    int string_slot;     /* a String's place among the instance's strings, -1 for none */",
        "    const char *text;    /* a String's start */",
        "} VariableInfo;",
        "static const VariableInfo VARIABLES[N_VARIABLES] = {",
        *rows,
        "};",
        *platform,
        *twin.extra(),
        "typedef struct ModelState ModelState;",
        f'#include "{twin.model}_model.h"',
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _carry_daqp(sources: Path) -> list[Path]:
    """DAQP's headers and C files copied into ``sources`` side by side; the copies.

    Side by side, because a tool puts that folder alone on the include path.
    """
    daqp = daqp_sources(CACHE_DIR)
    copies = []
    for path in [*sorted(daqp.include_folders[1].glob("*.h")), *daqp.sources]:
        if (sources / path.name).exists():
            raise RuntimeError(f"DAQP's {path.name} has the name of one of the FMU's own sources")
        copies.append(Path(shutil.copyfile(path, sources / path.name)))
    return copies


def build_native(python_fmu: Path, destination: Path, model_identifier: str = MODEL_IDENTIFIER) -> Path:
    """Build ``destination/<model_identifier>.fmu`` (FMI 2.0 or 3.0) from its PythonFMU twin's FMU ``python_fmu``.

    Raises
    ------
    RuntimeError
        No C compiler, or it failed (its message).

    """
    variant = VARIANTS[model_identifier]
    twin = variant.twin
    compiler = c_compiler()
    if compiler is None:
        raise RuntimeError("no C compiler (gcc) found")
    with zipfile.ZipFile(python_fmu) as archive:
        python_xml = archive.read("modelDescription.xml")
    with tempfile.TemporaryDirectory(prefix="stewart_native_") as temp:
        sources = Path(temp, "sources")
        sources.mkdir()
        digest = hashlib.sha256()
        if variant.has_functions:
            generator = ca.CodeGenerator(f"{variant.generated}.c", {"with_header": True})
            for function in twin.functions():
                generator.add(function)
            generator.generate(f"{sources}/")
            digest.update((sources / f"{variant.generated}.c").read_bytes())
            if variant.avx_copy:
                digest.update(write_avx_copy(sources / f"{variant.generated}.c", f"{twin.model}_").read_bytes())
        if twin.noise:
            tables = ziggurat_tables_header()
            digest.update(tables.encode())
            (sources / "ziggurat_tables.h").write_text(tables)
        for name in (*variant.sources, *variant.headers):
            if name not in variant.generated_files:
                text = (HERE / name).read_text()
                digest.update(text.encode())
                (sources / name).write_text(text)
        names = [v.name for v in twin.slave.VARIABLES]
        for name, text in (twin.headers(names) if twin.headers else {}).items():
            digest.update(text.encode())
            (sources / name).write_text(text)
        files = list(variant.sources)
        for copy in _carry_daqp(sources) if twin.daqp else []:
            digest.update(copy.read_bytes())
            files += [copy.name] if copy.suffix == ".c" else []
        guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"stewart-fmu:{model_identifier}:{digest.hexdigest()}"))
        (sources / "variables.h").write_text(variables_header(guid, variant))
        if variant.fmi3:
            (sources / "buildDescription.xml").write_bytes(build_description(model_identifier, files))
            variables = twin.slave.VARIABLES
            description = model_description_3(python_xml, guid, model_identifier, variables, twin.derivatives)
        else:
            description = model_description_2(python_xml, guid, model_identifier, files, twin.derivatives)
        binaries = {f"binaries/{variant.platform}/{model_identifier}.so": compiler}
        if shutil.which(WINDOWS_COMPILER) is not None:
            binaries[f"binaries/{variant.windows_platform}/{model_identifier}.dll"] = WINDOWS_COMPILER
        for member, tool in binaries.items():
            _link(tool, sources, variant, files, Path(temp, member))
        destination.mkdir(parents=True, exist_ok=True)
        target = destination / f"{model_identifier}.fmu"
        with atomic_path(target) as written, zipfile.ZipFile(written, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.writestr("modelDescription.xml", description)
            for member in binaries:
                fmu.write(Path(temp, member), member)
            for path in sorted(sources.iterdir()):
                fmu.write(path, f"sources/{path.name}")
    return target
