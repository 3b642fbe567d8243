"""Build ``StewartPlatformNative.fmu``: the plant as an FMI 2.0 co-simulation FMU in C, no Python at run time.

From the same CasADi model as the PythonFMU plant: CasADi generates C for the plant's step
(RK4, four substeps, the forces and the wrench held), the leg lengths and rates, and the
legs at home (the geometry check); ``plant_variables.h`` is generated from the PythonFMU
plant's variable table, so every name, unit, description, causality, variability, start and
value reference is the same, as is ``modelDescription.xml`` but for its identifier, GUID and
``SourceFiles``. ``fmi2_plant.c`` is the hand-written FMI glue. The FMU carries its sources
(``sources/``) and a ``linux64`` binary that needs only libc and libm.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import casadi as ca
import fmpy

from stewart_fmu.errors import MAX_STEP_SIZE_S
from stewart_fmu.files import atomic_path
from stewart_fmu.fmu.stewart_platform_fmu import StewartPlatform
from stewart_fmu.model.compiled import CACHE_DIR, CompileError, c_compiler, compile_cached
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import NOMINAL_STEP_S, rk4_step_function
from stewart_fmu.model.platform import HOME_POSE, MAX_ABS_PITCH_RAD
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, LEG_RATE_NAMES, POSE_NAMES, RATE_NAMES, WRENCH_NAMES

MODEL_IDENTIFIER = "StewartPlatformNative"
"""The FMI 2.0 variant's model identifier (and file stem) ..."""
MODEL_IDENTIFIER_3 = "StewartPlatformNative3"
"""... and the FMI 3.0 variant's."""
HERE = Path(__file__).resolve().parent
MODEL_SOURCE = "stewart_model"
CORE_SOURCES = ("plant_core.c", "plant_core.h")


WINDOWS_COMPILER = "x86_64-w64-mingw32-gcc"
"""mingw-w64's cross compiler: where it is found, the FMUs also carry a win64 binary."""


@dataclass(frozen=True)
class Variant:
    """One FMI version of the native plant: its identifier, FMI layer and binary folders (Linux, Windows)."""

    model_identifier: str
    layer: str
    platform: str
    windows_platform: str

    @property
    def sources(self) -> tuple[str, ...]:
        """The C files a tool compiles (the headers beside them)."""
        return (self.layer, "plant_core.c", f"{MODEL_SOURCE}.c")


VARIANTS = {
    MODEL_IDENTIFIER: Variant(MODEL_IDENTIFIER, "fmi2_plant.c", "linux64", "win64"),
    MODEL_IDENTIFIER_3: Variant(MODEL_IDENTIFIER_3, "fmi3_plant.c", "x86_64-linux", "x86_64-windows"),
}
_NAMED = (
    "L_min",
    "L_max",
    "d_lower_pod",
    "d_upper_pod",
    "I_platform_xx",
    "I_platform_yy",
    "I_platform_zz",
    "I_pod_axial",
    "I_pod_transverse",
)


def model_functions() -> list[ca.Function]:
    """The CasADi functions the core calls.

    ``native_step``, ``native_outputs`` and ``native_home_legs``, and the forward derivatives of
    the first two in one direction (``fwd1_native_step``, ``fwd1_native_outputs``: CasADi's
    forward mode, for the directional derivatives of the outputs after a step).
    """
    model = StewartModel()
    step = rk4_step_function(model)
    x, force, wrench = ca.MX.sym("x", 12), ca.MX.sym("F", 6), ca.MX.sym("w", 6)
    p, h = ca.MX.sym("p", model.n_params), ca.MX.sym("h")
    q, qd = x[:6], x[6:]
    native_step = ca.Function("native_step", [x, force, wrench, p, h], [step(x, force, wrench, p, h)])
    native_outputs = ca.Function("native_outputs", [x, p], [model.leg_lengths(q, p), model.leg_rates(q, qd, p)])
    return [
        native_step,
        native_outputs,
        ca.Function("native_home_legs", [p], [model.leg_vectors(ca.DM(HOME_POSE), p)]),
        native_step.forward(1),
        native_outputs.forward(1),
    ]


def _compiled_model(compiler: str, source: Path) -> Path:
    """The generated model compiled to an object file, cached by the source's hash (gcc takes half a minute)."""
    position_independent = [] if compiler == WINDOWS_COMPILER else ["-fPIC"]
    stem = f"{MODEL_SOURCE}_{Path(compiler).name}"
    try:
        return compile_cached(compiler, ["-O2", *position_independent, "-c"], source, CACHE_DIR, stem, ".o")[0]
    except CompileError as error:
        raise RuntimeError(f"the model: {error}") from None


def _link(compiler: str, sources: Path, variant: Variant, library: Path) -> None:
    """Compile the FMI layer and the core with ``compiler`` and link them with the cached model into ``library``."""
    headers = Path(fmpy.__file__).parent / "c-code"
    windows = compiler == WINDOWS_COMPILER
    command = [compiler, "-O2", "-shared", *([] if windows else ["-fPIC"]), f"-I{headers}", f"-I{sources}"]
    command += [str(sources / name) for name in variant.sources if name != f"{MODEL_SOURCE}.c"]
    command += [str(_compiled_model(compiler, sources / f"{MODEL_SOURCE}.c")), "-o", str(library), "-lm"]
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


def variables_header(guid: str, model_identifier: str = MODEL_IDENTIFIER) -> str:
    """``plant_variables.h``: the variable table by value reference, and the indices the core needs."""
    variables = list(StewartPlatform.VARIABLES)
    names = [v.name for v in variables]
    parameters = PlatformParameters.names()
    metadata = {spec.name: spec.metadata for spec in PlatformParameters.specs()}
    rows = []
    for variable in variables:
        kind = "TYPE_BOOLEAN" if isinstance(variable.start, bool) else "TYPE_REAL"
        causality = f"CAUSALITY_{variable.causality.upper()}"
        meta = metadata.get(variable.name, {})
        index = parameters.index(variable.name) if variable.name in parameters else -1
        tunable = int(variable.tunable)
        rows.append(
            f"    {{{_c_string(variable.name)}, {kind}, {causality}, {tunable}, {_c_number(float(variable.start))}, "
            f"{_c_number(meta.get('low', -math.inf))}, {_c_number(meta.get('high', math.inf))}, "
            f"{int(meta.get('low_open', False))}, {_c_string(variable.unit)}, {index}}},"
        )

    def first(group: tuple[str, ...]) -> int:
        start = names.index(group[0])
        if names[start : start + len(group)] != list(group):
            raise RuntimeError(f"the plant's variables {group[0]} .. {group[-1]} are not in one run")
        return start

    initial = tuple(f"{name}0" for name in POSE_NAMES + RATE_NAMES)
    indices = {
        "VR_FORCES": first(FORCE_NAMES),
        "VR_WRENCH": first(WRENCH_NAMES),
        "VR_STATE": first(POSE_NAMES + RATE_NAMES),
        "VR_LEGS": first(LEG_NAMES),
        "VR_LEG_RATES": first(LEG_RATE_NAMES),
        "VR_INITIAL": first(initial),
        "VR_STROKE_POLICY": names.index("stroke_limit_is_error"),
        **{f"VR_{name}": names.index(name) for name in _NAMED},
    }
    lines = [
        "/* Generated by stewart_fmu.native.build from the PythonFMU plant's variable table: do not edit. */",
        "#ifndef PLANT_VARIABLES_H",
        "#define PLANT_VARIABLES_H",
        "#include <math.h>",
        f"#define MODEL_GUID {_c_string(guid)}",
        f"#define MODEL_IDENTIFIER_TEXT {_c_string(model_identifier)}",
        f"#define N_VARIABLES {len(variables)}",
        f"#define N_PARAMS {len(parameters)}",
        f"#define MAX_ABS_PITCH {MAX_ABS_PITCH_RAD!r}",
        f"#define MAX_STEP_SIZE {float(MAX_STEP_SIZE_S)!r}",
        f"#define NOMINAL_STEP {NOMINAL_STEP_S!r}",
        "enum { TYPE_REAL, TYPE_BOOLEAN, TYPE_INTEGER, TYPE_STRING, TYPE_FLOAT32 };",
        "enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT };",
        *(f"#define {key} {value}" for key, value in indices.items()),
        "typedef struct {",
        "    const char *name;",
        "    int type, causality, tunable;",
        "    double start, low, high;",
        "    int low_open;",
        "    const char *unit;",
        "    int parameter_index; /* in the model's parameter vector, -1 for none */",
        "} VariableInfo;",
        "static const VariableInfo VARIABLES[N_VARIABLES] = {",
        *rows,
        "};",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def model_description_2(python_xml: bytes, guid: str, variant: Variant) -> bytes:
    """The PythonFMU plant's ``modelDescription.xml`` made this FMU's: identifier, GUID, tool, source files."""
    root = ElementTree.fromstring(python_xml)
    root.set("modelName", variant.model_identifier)
    root.set("guid", guid)
    root.set("generationTool", "stewart-fmu (CasADi generated C and an FMI 2.0 layer)")
    cosimulation = root.find("CoSimulation")
    cosimulation.set("modelIdentifier", variant.model_identifier)
    cosimulation.set("needsExecutionTool", "false")
    cosimulation.set("canNotUseMemoryManagementFunctions", "true")
    cosimulation.set("providesDirectionalDerivative", "true")
    files = ElementTree.SubElement(cosimulation, "SourceFiles")
    for name in variant.sources:
        ElementTree.SubElement(files, "File", name=name)
    return _xml(root)


def _xml(root: ElementTree.Element) -> bytes:
    ElementTree.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8") + b"\n"


def _text(value: object) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else repr(float(value))


def model_description_3(python_xml: bytes, guid: str, variant: Variant) -> bytes:
    """The FMI 3.0 ``modelDescription.xml``: the PythonFMU plant's variables, value references and units."""
    python = ElementTree.fromstring(python_xml)
    root = ElementTree.Element(
        "fmiModelDescription",
        fmiVersion="3.0",
        modelName=variant.model_identifier,
        instantiationToken=guid,
        description=python.get("description", ""),
        author=python.get("author", ""),
        generationTool="stewart-fmu (CasADi generated C and an FMI 3.0 layer)",
        variableNamingConvention="structured",
    )
    ElementTree.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=variant.model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
        canBeInstantiatedOnlyOncePerProcess="false",
        hasEventMode="false",
        providesDirectionalDerivatives="true",
    )
    units = ElementTree.SubElement(root, "UnitDefinitions")
    for unit in sorted({"s"} | {v.unit for v in StewartPlatform.VARIABLES if v.unit}):
        ElementTree.SubElement(units, "Unit", name=unit)
    ElementTree.SubElement(root, "DefaultExperiment", startTime="0", stopTime="20", stepSize="0.01")
    listing = ElementTree.SubElement(root, "ModelVariables")
    time = {"name": "time", "valueReference": str(len(StewartPlatform.VARIABLES)), "causality": "independent"}
    ElementTree.SubElement(listing, "Float64", time, variability="continuous", description="Simulation time", unit="s")
    outputs = []
    for reference, variable in enumerate(StewartPlatform.VARIABLES):
        attributes = {"name": variable.name, "valueReference": str(reference), "causality": variable.causality}
        if variable.causality == "parameter":
            attributes["variability"] = "tunable" if variable.tunable else "fixed"
        else:
            attributes["variability"] = "continuous"
        attributes["description"] = variable.description
        if variable.causality == "output":
            outputs.append(reference)
        else:
            attributes["start"] = _text(variable.start)
        if not isinstance(variable.start, bool) and variable.unit:
            attributes["unit"] = variable.unit
        ElementTree.SubElement(listing, "Boolean" if isinstance(variable.start, bool) else "Float64", attributes)
    structure = ElementTree.SubElement(root, "ModelStructure")
    for reference in outputs:  # outputs change only in fmi3DoStep: they depend on no input directly
        ElementTree.SubElement(structure, "Output", valueReference=str(reference), dependencies="")
    for reference in outputs:
        ElementTree.SubElement(structure, "InitialUnknown", valueReference=str(reference), dependencies="")
    return _xml(root)


def build_description(variant: Variant) -> bytes:
    """FMI 3.0's ``sources/buildDescription.xml``: what a tool compiles."""
    root = ElementTree.Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = ElementTree.SubElement(root, "BuildConfiguration", modelIdentifier=variant.model_identifier)
    files = ElementTree.SubElement(configuration, "SourceFileSet", language="C99")
    for name in variant.sources:
        ElementTree.SubElement(files, "SourceFile", name=name)
    return _xml(root)


def build_native(python_plant: Path, destination: Path, model_identifier: str = MODEL_IDENTIFIER) -> Path:
    """Build ``destination/<model_identifier>.fmu`` (FMI 2.0 or 3.0) from the PythonFMU plant FMU ``python_plant``.

    Raises
    ------
    RuntimeError
        No C compiler, or it failed (its message).

    """
    variant = VARIANTS[model_identifier]
    compiler = c_compiler()
    if compiler is None:
        raise RuntimeError("no C compiler (gcc) found")
    with zipfile.ZipFile(python_plant) as archive:
        python_xml = archive.read("modelDescription.xml")
    with tempfile.TemporaryDirectory(prefix="stewart_native_") as temp:
        sources = Path(temp, "sources")
        sources.mkdir()
        generator = ca.CodeGenerator(f"{MODEL_SOURCE}.c", {"with_header": True})
        for function in model_functions():
            generator.add(function)
        generator.generate(f"{sources}/")
        digest = hashlib.sha256((sources / f"{MODEL_SOURCE}.c").read_bytes())
        for name in (variant.layer, *CORE_SOURCES):
            text = (HERE / name).read_text()
            digest.update(text.encode())
            (sources / name).write_text(text)
        guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"stewart-fmu:{variant.model_identifier}:{digest.hexdigest()}"))
        (sources / "plant_variables.h").write_text(variables_header(guid, variant.model_identifier))
        if variant.layer.startswith("fmi3"):
            (sources / "buildDescription.xml").write_bytes(build_description(variant))
            description = model_description_3(python_xml, guid, variant)
        else:
            description = model_description_2(python_xml, guid, variant)
        binaries = {f"binaries/{variant.platform}/{variant.model_identifier}.so": compiler}
        if shutil.which(WINDOWS_COMPILER) is not None:
            binaries[f"binaries/{variant.windows_platform}/{variant.model_identifier}.dll"] = WINDOWS_COMPILER
        for member, tool in binaries.items():
            _link(tool, sources, variant, Path(temp, member))
        destination.mkdir(parents=True, exist_ok=True)
        target = destination / f"{variant.model_identifier}.fmu"
        with atomic_path(target) as written, zipfile.ZipFile(written, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.writestr("modelDescription.xml", description)
            for member in binaries:
                fmu.write(Path(temp, member), member)
            for path in sorted(sources.iterdir()):
                fmu.write(path, f"sources/{path.name}")
    return target
