"""The native FMUs' ``modelDescription.xml`` (FMI 2.0 and 3.0) and FMI 3.0 ``buildDescription.xml``.

The FMI 2.0 one is the PythonFMU twin's, made this FMU's (identifier, GUID, tool, source
files); the FMI 3.0 one is written from the twin's variable table, with the same value
references, starts and units.
"""

from __future__ import annotations

from collections.abc import Sequence
from xml.etree import ElementTree

from stewart_fmu.fmu.variables import Variable


def _xml(root: ElementTree.Element) -> bytes:
    ElementTree.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8") + b"\n"


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value) if isinstance(value, int) else repr(float(value))


def fmi3_type(variable: Variable) -> str:
    """The FMI 3.0 element of a variable: its start's Python type."""
    start = variable.start
    if isinstance(start, bool):
        return "Boolean"
    if isinstance(start, int):
        return "Int32"
    return "String" if isinstance(start, str) else "Float64"


def model_description_2(
    python_xml: bytes, guid: str, model_identifier: str, sources: Sequence[str], derivatives: bool
) -> bytes:
    """The PythonFMU twin's ``modelDescription.xml`` made this FMU's: identifier, GUID, tool, source files."""
    root = ElementTree.fromstring(python_xml)
    root.set("modelName", model_identifier)
    root.set("guid", guid)
    root.set("generationTool", "stewart-fmu (CasADi generated C and an FMI 2.0 layer)")
    cosimulation = root.find("CoSimulation")
    cosimulation.set("modelIdentifier", model_identifier)
    cosimulation.set("needsExecutionTool", "false")
    cosimulation.set("canNotUseMemoryManagementFunctions", "true")
    cosimulation.set("providesDirectionalDerivative", "true" if derivatives else "false")
    files = ElementTree.SubElement(cosimulation, "SourceFiles")
    for name in sources:
        ElementTree.SubElement(files, "File", name=name)
    return _xml(root)


def model_description_3(
    python_xml: bytes, guid: str, model_identifier: str, variables: Sequence[Variable], derivatives: bool
) -> bytes:
    """The FMI 3.0 ``modelDescription.xml``: the twin's variables, value references and units."""
    python = ElementTree.fromstring(python_xml)
    root = ElementTree.Element(
        "fmiModelDescription",
        fmiVersion="3.0",
        modelName=model_identifier,
        instantiationToken=guid,
        description=python.get("description", ""),
        author=python.get("author", ""),
        generationTool="stewart-fmu (CasADi generated C and an FMI 3.0 layer)",
        variableNamingConvention="structured",
    )
    ElementTree.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
        canBeInstantiatedOnlyOncePerProcess="false",
        hasEventMode="false",
        providesDirectionalDerivatives="true" if derivatives else "false",
    )
    units = ElementTree.SubElement(root, "UnitDefinitions")
    for unit in sorted({"s"} | {v.unit for v in variables if v.unit and fmi3_type(v) == "Float64"}):
        ElementTree.SubElement(units, "Unit", name=unit)
    ElementTree.SubElement(root, "DefaultExperiment", startTime="0", stopTime="20", stepSize="0.01")
    listing = ElementTree.SubElement(root, "ModelVariables")
    time = {"name": "time", "valueReference": str(len(variables)), "causality": "independent"}
    ElementTree.SubElement(listing, "Float64", time, variability="continuous", description="Simulation time", unit="s")
    outputs = []
    for reference, variable in enumerate(variables):
        kind = fmi3_type(variable)
        attributes = {"name": variable.name, "valueReference": str(reference), "causality": variable.causality}
        if variable.causality == "parameter":
            attributes["variability"] = "tunable" if variable.tunable else "fixed"
        else:
            attributes["variability"] = "continuous" if kind == "Float64" else "discrete"
        attributes["description"] = variable.description
        if variable.causality == "output":
            outputs.append(reference)
        elif kind != "String":
            attributes["start"] = _text(variable.start)
        if kind == "Float64" and variable.unit:
            attributes["unit"] = variable.unit
        element = ElementTree.SubElement(listing, kind, attributes)
        if kind == "String" and variable.causality != "output":
            ElementTree.SubElement(element, "Start", value=variable.start)
    structure = ElementTree.SubElement(root, "ModelStructure")
    for reference in outputs:  # outputs change only in fmi3DoStep: they depend on no input directly
        ElementTree.SubElement(structure, "Output", valueReference=str(reference), dependencies="")
    for reference in outputs:
        ElementTree.SubElement(structure, "InitialUnknown", valueReference=str(reference), dependencies="")
    return _xml(root)


def build_description(model_identifier: str, sources: Sequence[str]) -> bytes:
    """FMI 3.0's ``sources/buildDescription.xml``: what a tool compiles."""
    root = ElementTree.Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = ElementTree.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    files = ElementTree.SubElement(configuration, "SourceFileSet", language="C99")
    for name in sources:
        ElementTree.SubElement(files, "SourceFile", name=name)
    # The model calls libm (sin, atan2, tanh ...), which is a library of its own on Linux: a build
    # that does not link it makes a binary that loads only into a process that already has libm.
    ElementTree.SubElement(
        configuration, "Library", name="m", external="true", description="the C math library (link with -lm)"
    )
    return _xml(root)
