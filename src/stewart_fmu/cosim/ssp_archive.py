"""``stewart-fmu export-ssp``: a scenario as one self-contained ``.ssp`` archive for SSP tools.

The archive holds the scenario's ``SystemStructure.ssd`` and its FMUs under ``resources/``,
with the SSD's sources pointing there, and what the importers of other tools read:
libcosim's step (already in the DefaultExperiment), OpenModelica's fixed-step master on the
system (OMSimulator's importer needs it), and the trajectory bound by number beside its name
(OMSimulator drops String parameter bindings). libcosim and ecos open the archive as it is;
so does :func:`load_scenario_archive`, for the project's master.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.ssp import (
    NAMESPACES,
    SSD_FILE,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_inputs,
    swap_fmus,
)
from stewart_fmu.cosim.unpacking import unpack
from stewart_fmu.files import atomic_path, refuse_overwriting
from stewart_fmu.trajectories import TRAJECTORIES

OMS_NAMESPACE = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
RESOURCES = "resources"


def _element(tag: str, prefix: str = "ssd") -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


def _bind_trajectory_by_number(component: ElementTree.Element) -> None:
    """Beside a String ``trajectory`` binding, the same trajectory as ``trajectory_number`` (1 ..)."""
    for parameter in component.iter(_element("Parameter", "ssv")):
        value = parameter.find(_element("String", "ssv"))
        if parameter.get("name") != "trajectory" or value is None or value.get("value") not in TRAJECTORIES:
            continue
        number = ElementTree.Element(_element("Parameter", "ssv"), name="trajectory_number")
        ElementTree.SubElement(
            number, _element("Integer", "ssv"), value=str(list(TRAJECTORIES).index(value.get("value")) + 1)
        )
        listing = next(p for p in component.iter(_element("Parameters", "ssv")) if parameter in list(p))
        listing.append(number)
        connectors = component.find(_element("Connectors"))
        connector = ElementTree.SubElement(
            connectors, _element("Connector"), name="trajectory_number", kind="parameter"
        )
        ElementTree.SubElement(connector, _element("Integer", "ssc"))
        return


def _openmodelica_master(system: ElementTree.Element, step: float) -> None:
    """OMSimulator's fixed-step master on the system, in the system's Annotations (its last child)."""
    annotations = system.find(_element("Annotations"))
    if annotations is None:
        annotations = ElementTree.SubElement(system, _element("Annotations"))
    annotation = ElementTree.SubElement(annotations, _element("Annotation", "ssc"), type="org.openmodelica")
    information = ElementTree.SubElement(
        ElementTree.SubElement(annotation, f"{{{OMS_NAMESPACE}}}Annotations"),
        f"{{{OMS_NAMESPACE}}}SimulationInformation",
    )
    ElementTree.SubElement(
        information,
        f"{{{OMS_NAMESPACE}}}FixedStepMaster",
        description="oms-ma",
        stepSize=f"{step:f}",
        absoluteTolerance="0.000100",
        relativeTolerance="0.000100",
    )


def export_ssp(folder: Path, out: Path, fmus: dict[str, Path] | None = None, native: bool = False) -> Path:
    """Write scenario ``folder`` as the archive ``out`` (see the module's docstring); return ``out``.

    ``fmus`` puts other FMU files in for some components (``{component: path}``, as
    ``stewart-fmu run --fmu`` does), for example the native plant; ``native`` puts in every
    native twin (the others keep their FMUs).

    Raises
    ------
    ScenarioError
        The scenario cannot be read, or an FMU it names is missing.

    """
    scenario = load_scenario(folder)  # checked: the FMUs resolved, the SSD valid
    swap_fmus(scenario, fmus or {})
    if native:
        use_native_twins(scenario, fmus or {})
    refuse_overwriting(out, scenario_inputs(scenario))
    return write_archive(scenario, out)


def write_archive(scenario: Scenario, out: Path) -> Path:
    """Write a loaded scenario, with its components' FMU files as they are now, as the archive ``out``."""
    for prefix, uri in {**NAMESPACES, "oms": OMS_NAMESPACE}.items():
        ElementTree.register_namespace(prefix, uri)
    root = ElementTree.parse(scenario.folder / SSD_FILE).getroot()
    files: dict[str, Path] = {}
    for component, spec in zip(root.iter(_element("Component")), scenario.components, strict=True):
        if not spec.source.is_file():
            raise ScenarioError(f"scenario {scenario.name}: component {spec.name!r}: FMU not found: {spec.source}")
        if files.get(spec.source.name, spec.source) != spec.source:
            raise ScenarioError(f"scenario {scenario.name}: two different FMUs are named {spec.source.name}")
        files[spec.source.name] = spec.source
        component.set("source", f"{RESOURCES}/{spec.source.name}")
        _bind_trajectory_by_number(component)
    _openmodelica_master(root.find(_element("System")), scenario.step_size)
    ElementTree.indent(root)
    text = '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"
    with atomic_path(out) as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_FILE, text)
        for name, path in sorted(files.items()):
            archive.write(path, f"{RESOURCES}/{name}")
    return out


def load_scenario_archive(path: Path) -> Scenario:
    """The scenario of an ``.ssp`` archive, unpacked once into the cache (by the archive's hash).

    It is unpacked into a folder of its own and renamed into place, so two runs that unpack
    one archive at once do not meet: the one that loses the race uses the winner's folder. An
    archive beyond the unpacking bounds, or corrupt, is refused and leaves nothing behind.
    """
    path = Path(path)
    try:
        with open(path, "rb") as file:
            digest = hashlib.file_digest(file, "sha256").hexdigest()[:16]
    except OSError as error:
        raise ScenarioError(f"{path}: cannot read it ({error.strerror})") from None
    from stewart_fmu.model.compiled import CACHE_DIR  # (imported here: it brings CasADi, which a run does not need)

    folder = CACHE_DIR / "ssp" / f"{path.stem}_{digest}"
    if not (folder / SSD_FILE).is_file():
        folder.parent.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
        try:
            unpack(path, partial)
            try:
                os.rename(partial, folder)
            except OSError:  # another run put it in place first (or left an empty folder there)
                if not (folder / SSD_FILE).is_file():
                    raise
        finally:
            shutil.rmtree(partial, ignore_errors=True)
    return load_scenario(folder)
