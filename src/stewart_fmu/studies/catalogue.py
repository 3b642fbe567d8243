"""The project's scenarios: trajectory, controller and plant in a closed loop, written as SSP 1.0.

:func:`write_scenarios` writes the eight reference scenarios (every trajectory with every
controller of :data:`~stewart_fmu.controllers.CONTROLLERS`), following conventions that both
fmpy's reader and libcosim accept: parameter bindings on the components, every parameter set
named ``default``, connectors only where wired, set or recorded.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from stewart_fmu.controllers import CONTROLLERS, ControllerKind
from stewart_fmu.cosim.ssp import NAMESPACES, SSD_FILE, ScenarioError, value_text, value_type
from stewart_fmu.files import write_text_atomically
from stewart_fmu.fmu.recipes import RECIPES
from stewart_fmu.names import (
    CONTROLLER,
    DISTURBANCE,
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    MEASURED_SUFFIX,
    PLANT_OUTPUT_NAMES,
    PLATFORM,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
    SENSORS,
    TRAJECTORY,
    WRENCH_NAMES,
)
from stewart_fmu.trajectories import TRAJECTORIES

WALL_TIME_COLUMNS = tuple(sorted({f"{CONTROLLER}.{name}" for kind in CONTROLLERS.values() for name in kind.wall_times}))
"""Recorded controller outputs that are wall times, not results (no two runs agree on them)."""
ALGORITHM_ANNOTATION = "org.stewart-fmu"
"""Type of the DefaultExperiment annotation that names the step order a scenario is meant for."""
_FMUS = {recipe.component: recipe.model_identifier for recipe in RECIPES.values() if recipe.role != "controller"}
"""Each component's FMU (the controller's comes from its row of the controller table)."""


@dataclass(frozen=True)
class LoopSpec:
    """One closed loop of a system: trajectory, controller, plant, their names prefixed.

    ``parameters`` adds parameter bindings: component (``"platform"``, ...) -> ``{name: value}``.
    ``disturbance`` adds the Disturbance FMU on the plant's wrench inputs; ``sensors`` the
    Sensors FMU between the plant and the controller; ``legs_only`` has the controller measure
    the leg lengths and rates only (with its :attr:`ControllerKind.leg_encoder_bindings`).
    """

    trajectory: str
    controller: str
    prefix: str = ""
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    disturbance: bool = False
    sensors: bool = False
    legs_only: bool = False

    @property
    def kind(self) -> ControllerKind:
        """The controller's row of the controller table."""
        if self.trajectory not in TRAJECTORIES or self.controller not in CONTROLLERS:
            raise ScenarioError(
                f"no loop {self.trajectory}_{self.controller}; {list(TRAJECTORIES)} x {list(CONTROLLERS)}"
            )
        return CONTROLLERS[self.controller]

    @property
    def components(self) -> tuple[str, ...]:
        """Its components in the Gauss-Seidel order: sources before what reads them, the plant last."""
        optional = ((DISTURBANCE, self.disturbance), (SENSORS, self.sensors))
        return (TRAJECTORY, *(name for name, present in optional if present), CONTROLLER, PLATFORM)

    @property
    def measured(self) -> tuple[str, ...]:
        """The plant outputs the controller reads."""
        return LEG_NAMES + LEG_RATE_NAMES if self.legs_only else self.kind.measured

    def wiring(self) -> list[tuple[str, str, str, str]]:
        """Connections (start element, connector, end element, connector), names not yet prefixed."""
        kind = self.kind
        if self.sensors:
            measurement = [
                *((PLATFORM, name, SENSORS, name) for name in PLANT_OUTPUT_NAMES),
                *((SENSORS, f"{name}{MEASURED_SUFFIX}", CONTROLLER, name) for name in self.measured),
            ]
        else:
            measurement = [(PLATFORM, name, CONTROLLER, name) for name in self.measured]
        return [
            *((TRAJECTORY, name, CONTROLLER, name) for name in kind.references),
            *measurement,
            *((CONTROLLER, name, PLATFORM, name) for name in FORCE_NAMES),
            *((DISTURBANCE, name, PLATFORM, name) for name in (WRENCH_NAMES if self.disturbance else ())),
        ]

    def bindings(self) -> dict[str, list[tuple[str, str, Any]]]:
        """Parameter bindings per component: (name, SSP type, value)."""
        kind = self.kind
        controller = {**kind.bindings, **(kind.leg_encoder_bindings if self.legs_only else {})}
        if self.sensors:  # what the controller assumes of its measurement: what the Sensors do
            sensors = self.parameters.get(SENSORS, {})
            controller.update({name: sensors[name] for name in kind.sensor_bindings if name in sensors})
        parameters: dict[str, list[tuple[str, str, Any]]] = {TRAJECTORY: [("trajectory", "String", self.trajectory)]}
        if controller:
            parameters[CONTROLLER] = [(n, value_type(v), v) for n, v in controller.items()]
        for component, values in self.parameters.items():
            if component not in self.components:
                raise ScenarioError(f"parameters for {component!r}, which loop {self.trajectory} does not have")
            parameters.setdefault(component, []).extend((n, value_type(v), v) for n, v in values.items())
        return parameters


def _connector(parent: ElementTree.Element, name: str, kind: str, kind_type: str = "Real") -> None:
    connector = ElementTree.SubElement(parent, f"{{{NAMESPACES['ssd']}}}Connector", name=name, kind=kind)
    ElementTree.SubElement(connector, f"{{{NAMESPACES['ssc']}}}{kind_type}")


def _add_loop(elements: ElementTree.Element, wires: list, loop: LoopSpec, fmu_folder: str) -> None:
    ssd, ssv = (f"{{{NAMESPACES[k]}}}" for k in ("ssd", "ssv"))
    kind = loop.kind
    wiring = loop.wiring()
    # Outputs recorded although not wired: the whole plant state and reference, the controller's extras.
    recorded = {
        TRAJECTORY: [(name, "Real") for name in REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES],
        CONTROLLER: list(kind.recorded),
        PLATFORM: [(name, "Real") for name in POSE_NAMES + RATE_NAMES + LEG_NAMES + LEG_RATE_NAMES],
    }
    parameters = loop.bindings()
    sources = {**_FMUS, CONTROLLER: kind.model_identifier}
    for component in loop.components:
        element = ElementTree.SubElement(
            elements,
            f"{ssd}Component",
            name=loop.prefix + component,
            source=f"{fmu_folder}/{sources[component]}.fmu",
            type="application/x-fmu-sharedlibrary",
        )
        connectors = ElementTree.SubElement(element, f"{ssd}Connectors")
        for *_, end, end_name in wiring:
            if end == component:
                _connector(connectors, end_name, "input")
        outputs = [(name, "Real") for start, name, _, _ in wiring if start == component] + recorded.get(component, [])
        for output, kind_type in dict(outputs).items():
            _connector(connectors, output, "output", kind_type)
        for parameter, kind_type, _ in parameters.get(component, []):
            _connector(connectors, parameter, "parameter", kind_type)
        if component in parameters:
            bindings = ElementTree.SubElement(element, f"{ssd}ParameterBindings")
            binding = ElementTree.SubElement(bindings, f"{ssd}ParameterBinding")
            values = ElementTree.SubElement(binding, f"{ssd}ParameterValues")
            parameter_set = ElementTree.SubElement(values, f"{ssv}ParameterSet", version="1.0", name="default")
            listing = ElementTree.SubElement(parameter_set, f"{ssv}Parameters")
            for parameter, kind_type, value in parameters[component]:
                entry = ElementTree.SubElement(listing, f"{ssv}Parameter", name=parameter)
                ElementTree.SubElement(entry, f"{ssv}{kind_type}", value=value_text(value))
    wires.extend((loop.prefix + a, b, loop.prefix + c, d) for a, b, c, d in wiring)


def system_xml(
    name: str,
    loops: list[LoopSpec],
    fmu_folder: str = "../../fmus",
    stop_time: float = 20.0,
    algorithm: str | None = None,
) -> str:
    """A ``SystemStructure.ssd`` of one or several closed loops (components in loop order).

    ``algorithm`` (``"jacobi"``, ``"gauss-seidel"``) names the step order the scenario is
    meant for, in an annotation that the project's master reads as its default.
    """
    for prefix, uri in NAMESPACES.items():
        ElementTree.register_namespace(prefix, uri)
    ssd, ssc = (f"{{{NAMESPACES[k]}}}" for k in ("ssd", "ssc"))
    root = ElementTree.Element(f"{ssd}SystemStructureDescription", version="1.0", name=name)
    system = ElementTree.SubElement(root, f"{ssd}System", name=name)
    elements = ElementTree.SubElement(system, f"{ssd}Elements")
    wires: list[tuple[str, str, str, str]] = []
    for loop in loops:
        _add_loop(elements, wires, loop, fmu_folder)
    connections = ElementTree.SubElement(system, f"{ssd}Connections")
    for start, start_name, end, end_name in wires:
        ElementTree.SubElement(
            connections,
            f"{ssd}Connection",
            startElement=start,
            startConnector=start_name,
            endElement=end,
            endConnector=end_name,
        )
    stop = float(stop_time)
    stop_text = str(int(stop)) if stop.is_integer() and abs(stop) < 2**53 else repr(stop)  # exact, "20" for 20 s
    experiment = ElementTree.SubElement(root, f"{ssd}DefaultExperiment", startTime="0", stopTime=stop_text)
    annotations = ElementTree.SubElement(experiment, f"{ssd}Annotations")
    annotation = ElementTree.SubElement(annotations, f"{ssc}Annotation", type="com.opensimulationplatform")
    # libcosim reads the step from osp:Algorithm/osp:FixedStepAlgorithm in this annotation.
    osp_algorithm = ElementTree.SubElement(annotation, f"{{{NAMESPACES['osp']}}}Algorithm")
    ElementTree.SubElement(osp_algorithm, f"{{{NAMESPACES['osp']}}}FixedStepAlgorithm", baseStepSize="0.01")
    if algorithm is not None:
        ours = ElementTree.SubElement(annotations, f"{ssc}Annotation", type=ALGORITHM_ANNOTATION)
        ElementTree.SubElement(ours, f"{{{NAMESPACES['sf']}}}Master", algorithm=algorithm)
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"


def scenario_xml(trajectory: str, controller: str, fmu_folder: str = "../../fmus", stop_time: float = 20.0) -> str:
    """The ``SystemStructure.ssd`` text of scenario ``<trajectory>_<controller>``."""
    return system_xml(f"{trajectory}_{controller}", [LoopSpec(trajectory, controller)], fmu_folder, stop_time)


def scenario_names() -> list[str]:
    """The eight reference scenarios: every trajectory with every controller (NMPC, PID)."""
    return [f"{trajectory}_{controller}" for trajectory in TRAJECTORIES for controller in CONTROLLERS]


def fmu_folder_from(scenario: Path, fmus: Path) -> str:
    """The SSD's path to the FMU folder ``fmus`` from the scenario folder ``scenario`` (relative, with ``/``)."""
    return Path(os.path.relpath(Path(fmus).resolve(), Path(scenario).resolve())).as_posix()


def write_ssds(folder: Path, names: Iterable[str], xml: Callable[[str, str], str], fmus: Path) -> list[Path]:
    """Write ``folder/<name>/SystemStructure.ssd`` for each name, as ``xml(name, path to fmus from there)``."""
    written = []
    for name in names:
        target = folder / name / SSD_FILE
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomically(target, xml(name, fmu_folder_from(target.parent, fmus)))
        written.append(target)
    return written


def write_scenarios(folder: Path, fmus: Path | None = None) -> list[Path]:
    """Write the eight reference scenarios into ``folder/<name>/SystemStructure.ssd``.

    Parameters
    ----------
    folder : Path
        The scenarios' folder.
    fmus : Path, optional
        Where their FMUs are (default: ``fmus`` beside ``folder``).

    """
    fmus = Path(folder).resolve().parent / "fmus" if fmus is None else fmus
    return write_ssds(folder, scenario_names(), lambda name, path: scenario_xml(*name.rsplit("_", 1), path), fmus)
