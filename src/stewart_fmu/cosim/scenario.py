"""Scenarios: a folder with a plain SSP 1.0 ``SystemStructure.ssd`` (SPEC.md section 7).

:func:`load_scenario` reads one with fmpy's SSD reader (which validates it against the SSP
schema) and adds what that reader leaves out: the ``DefaultExperiment`` (start and stop time,
and the step from the ``osp:FixedStepAlgorithm`` annotation that libcosim reads too) and the
parameter values typed. :func:`write_scenario` writes the project's eight scenarios, following
conventions that both fmpy's reader and libcosim accept: parameter bindings on the components,
every parameter set named ``default``, connectors only where wired, set or recorded.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from fmpy.ssp.ssd import read_ssd

from stewart_fmu.errors import StewartError
from stewart_fmu.model.platform import FORCE_NAMES, LEG_NAMES, LEG_RATE_NAMES, POSE_NAMES, RATE_NAMES
from stewart_fmu.trajectories import REFERENCE_POSE_NAMES, REFERENCE_RATE_NAMES, TRAJECTORIES

SSD_FILE = "SystemStructure.ssd"
PID_SCENARIO_KD = 25.0
"""Derivative gain (N s/m) that the PID scenarios bind (see :func:`scenario_xml`)."""
CONTROLLERS = ("nmpc", "pid")
TRAJECTORY, CONTROLLER, PLATFORM = "trajectory", "controller", "platform"
"""Component names in the project's scenarios (results columns are ``<component>.<variable>``)."""
WALL_TIME_COLUMNS = (f"{CONTROLLER}.solve_time", f"{CONTROLLER}.preparation_time")
"""Recorded NMPC outputs that are wall times, not results (no two runs agree on them)."""

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


class ScenarioError(StewartError):
    """A scenario that cannot be read or run (the message names the file and the problem)."""


@dataclass(frozen=True)
class Connector:
    """A connector of a component: an FMU variable that is wired, set or recorded."""

    name: str
    kind: str  # "input", "output" or "parameter"


@dataclass
class ComponentSpec:
    """One FMU of a scenario, its connectors and its parameter values."""

    name: str
    source: Path
    connectors: list[Connector] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector -> end_element.end_connector``."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


@dataclass
class Scenario:
    """A scenario read from its ``SystemStructure.ssd``."""

    name: str
    folder: Path
    components: list[ComponentSpec]
    connections: list[Connection]
    start_time: float
    stop_time: float
    step_size: float

    def steps_until(self, stop_time: float | None = None) -> int:
        """Number of steps from the start to ``stop_time`` (s; the scenario's by default).

        Raises
        ------
        ScenarioError
            The stop time is not a whole number (at least one) of steps after the start.

        """
        stop = self.stop_time if stop_time is None else float(stop_time)
        count = (stop - self.start_time) / self.step_size
        if not count >= 1 or abs(count - round(count)) > 1e-9 * max(1.0, count):
            raise ScenarioError(
                f"stop time = {stop:g} s is not a whole number (>= 1) of steps of {self.step_size:g} s "
                f"after the start time {self.start_time:g} s"
            )
        return round(count)

    def require_fmus(self) -> None:
        """Raise :class:`ScenarioError` naming the first component whose FMU file is missing."""
        for component in self.components:
            if not component.source.is_file():
                raise ScenarioError(
                    f"scenario {self.name}: component {component.name!r}: FMU not found: {component.source} "
                    "(build the FMUs with `make fmus`)"
                )


def _typed(kind: str | None, value: str | None, where: str) -> Any:
    try:
        if kind == "Real":
            return float(value)
        if kind in ("Integer", "Enumeration"):
            return int(value)
        if kind == "Boolean":
            if value not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return value in ("true", "1")
        return str(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: {value!r} is not a valid {kind} value") from None


def _experiment(root: ElementTree.Element, where: str) -> tuple[float, float, float]:
    experiment = root.find("ssd:DefaultExperiment", _NS)
    if experiment is None:
        raise ScenarioError(f"{where}: no DefaultExperiment (it gives the start and stop time)")
    algorithm = experiment.find(".//osp:FixedStepAlgorithm", _NS)
    if algorithm is None or algorithm.get("baseStepSize") is None:
        raise ScenarioError(f"{where}: no osp:FixedStepAlgorithm baseStepSize annotation in its DefaultExperiment")
    try:
        start = float(experiment.get("startTime", "0"))
        stop = float(experiment.get("stopTime"))
        step = float(algorithm.get("baseStepSize"))
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: DefaultExperiment needs numeric startTime, stopTime and baseStepSize") from None
    if not step > 0 or not stop > start:
        raise ScenarioError(f"{where}: needs baseStepSize > 0 and stopTime > startTime (got {step}, {start}, {stop})")
    return start, stop, step


def load_scenario(folder: Path | str) -> Scenario:
    """Read and check ``folder/SystemStructure.ssd``.

    Raises
    ------
    ScenarioError
        Missing file, invalid XML or schema, no experiment, a connection to an undeclared
        connector; the message names the file.

    """
    folder = Path(folder)
    path = folder / SSD_FILE
    if not path.is_file():
        raise ScenarioError(f"{path}: not found (a scenario is a folder holding {SSD_FILE})")
    text = path.read_bytes()
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ScenarioError(f"{path}: not well-formed XML ({error})") from None
    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w") as ssp:  # fmpy's reader opens an .ssp archive
        ssp.writestr(SSD_FILE, text)
    try:
        ssd = read_ssd(archive, validate=True)
    except Exception as error:  # noqa: BLE001 - lxml schema errors come in several types
        # fmpy: "Failed to validate SystemStructure.ssd:" then one line per schema error.
        lines = str(error).strip().splitlines() or [type(error).__name__]
        detail = lines[1] if len(lines) > 1 and lines[0].startswith("Failed to validate") else lines[0]
        raise ScenarioError(f"{path}: not a valid SSP 1.0 system structure ({detail.strip()})") from None
    start, stop, step = _experiment(root, str(path))

    components = []
    for element in ssd.system.elements:
        if element.source is None:
            raise ScenarioError(f"{path}: component {element.name!r} has no source FMU")
        spec = ComponentSpec(element.name, (folder / element.source).resolve())
        spec.connectors = [Connector(c.name, c.kind) for c in element.connectors]
        for binding in element.parameterBindings:
            for parameter_set in binding.parameterValues:
                for parameter in parameter_set.parameters:
                    where = f"{path}: {element.name}.{parameter.name}"
                    spec.parameters[parameter.name] = _typed(parameter.type, parameter.value, where)
        components.append(spec)
    connections = [
        Connection(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections
    ]
    declared = {(c.name, k.name): k.kind for c in components for k in c.connectors}
    for connection in connections:
        for element, connector, kind in (
            (connection.start_element, connection.start_connector, "output"),
            (connection.end_element, connection.end_connector, "input"),
        ):
            if (element, connector) not in declared:
                raise ScenarioError(f"{path}: connection uses {element}.{connector}, which no component declares")
            if declared[(element, connector)] != kind:
                raise ScenarioError(f"{path}: connection uses {element}.{connector} as an {kind}")
    return Scenario(ssd.system.name or folder.name, folder, components, connections, start, stop, step)


# -- writing the project's scenarios ------------------------------------------------------
def _wiring(controller: str) -> list[tuple[str, str, str, str]]:
    """Connections (start element, connector, end element, connector) of a scenario."""
    references = REFERENCE_POSE_NAMES + (REFERENCE_RATE_NAMES if controller == "nmpc" else ())
    measured = POSE_NAMES + RATE_NAMES if controller == "nmpc" else LEG_NAMES + LEG_RATE_NAMES
    return [
        *((TRAJECTORY, name, CONTROLLER, name) for name in references),
        *((PLATFORM, name, CONTROLLER, name) for name in measured),
        *((CONTROLLER, name, PLATFORM, name) for name in FORCE_NAMES),
    ]


def _connector(parent: ElementTree.Element, name: str, kind: str, kind_type: str = "Real") -> None:
    connector = ElementTree.SubElement(parent, f"{{{_NS['ssd']}}}Connector", name=name, kind=kind)
    ElementTree.SubElement(connector, f"{{{_NS['ssc']}}}{kind_type}")


@dataclass(frozen=True)
class LoopSpec:
    """One closed loop of a system: trajectory, controller, plant, their names prefixed.

    ``parameters`` adds parameter bindings: component (``"platform"``, ...) -> ``{name: value}``.
    """

    trajectory: str
    controller: str
    prefix: str = ""
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)


def value_text(value: Any) -> str:
    """A parameter value as SSP and FMI XML write it (``true``/``false`` for booleans)."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def _kind_of(value: Any) -> str:
    return {bool: "Boolean", int: "Integer", str: "String"}.get(type(value), "Real")


def _add_loop(elements: ElementTree.Element, wires: list, loop: LoopSpec, fmu_folder: str) -> None:
    ssd, ssv = (f"{{{_NS[k]}}}" for k in ("ssd", "ssv"))
    if loop.trajectory not in TRAJECTORIES or loop.controller not in CONTROLLERS:
        raise ScenarioError(f"no loop {loop.trajectory}_{loop.controller}; {list(TRAJECTORIES)} x {CONTROLLERS}")
    wiring = _wiring(loop.controller)
    # Outputs recorded although not wired: the whole plant state and reference, the NMPC's timing.
    recorded = {
        TRAJECTORY: [(name, "Real") for name in REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES],
        CONTROLLER: [("solve_time", "Real"), ("preparation_time", "Real"), ("status", "Integer")]
        if loop.controller == "nmpc"
        else [],
        PLATFORM: [(name, "Real") for name in POSE_NAMES + RATE_NAMES + LEG_NAMES + LEG_RATE_NAMES],
    }
    parameters = {TRAJECTORY: [("trajectory", "String", loop.trajectory)]}
    if loop.controller == "pid":
        # The paper's kd = 10 N s/m leaves the PID unstable on this plant: with kp = 200 and
        # ki = 800, the Routh criterion kd kp > m ki needs kd > 14.3 N s/m for the heaviest
        # leg-space mode (3.57 kg, tilt). Jacobi order's extra step of delay destabilises large
        # kd: of 22, 25 and 27 N s/m only 25 keeps all four trajectories inside the stroke for
        # 20 s in both orders (kd = 40 tracked better in Gauss-Seidel order only).
        parameters[CONTROLLER] = [("kd", "Real", PID_SCENARIO_KD)]
    for component, values in loop.parameters.items():
        parameters.setdefault(component, []).extend((n, _kind_of(v), v) for n, v in values.items())
    sources = {TRAJECTORY: "Trajectory", CONTROLLER: loop.controller.upper(), PLATFORM: "StewartPlatform"}
    for component in (TRAJECTORY, CONTROLLER, PLATFORM):  # the Gauss-Seidel order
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
        outputs = [(name, "Real") for start, name, _, _ in wiring if start == component] + recorded[component]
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


def system_xml(name: str, loops: list[LoopSpec], fmu_folder: str = "../../fmus", stop_time: float = 20.0) -> str:
    """A ``SystemStructure.ssd`` of one or several closed loops (components in loop order)."""
    for prefix, uri in _NS.items():
        ElementTree.register_namespace(prefix, uri)
    ssd, ssc = (f"{{{_NS[k]}}}" for k in ("ssd", "ssc"))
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
    experiment = ElementTree.SubElement(root, f"{ssd}DefaultExperiment", startTime="0", stopTime=f"{stop_time:g}")
    annotation = ElementTree.SubElement(
        ElementTree.SubElement(experiment, f"{ssd}Annotations"), f"{ssc}Annotation", type="com.opensimulationplatform"
    )
    # libcosim reads the step from osp:Algorithm/osp:FixedStepAlgorithm in this annotation.
    algorithm = ElementTree.SubElement(annotation, f"{{{_NS['osp']}}}Algorithm")
    ElementTree.SubElement(algorithm, f"{{{_NS['osp']}}}FixedStepAlgorithm", baseStepSize="0.01")
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"


def scenario_xml(trajectory: str, controller: str, fmu_folder: str = "../../fmus", stop_time: float = 20.0) -> str:
    """The ``SystemStructure.ssd`` text of scenario ``<trajectory>_<controller>``."""
    return system_xml(f"{trajectory}_{controller}", [LoopSpec(trajectory, controller)], fmu_folder, stop_time)


def scenario_names() -> list[str]:
    """The eight reference scenarios: every trajectory with NMPC and with PID."""
    return [f"{trajectory}_{controller}" for trajectory in TRAJECTORIES for controller in CONTROLLERS]


def write_scenarios(folder: Path) -> list[Path]:
    """Write the eight reference scenarios into ``folder`` (``folder/<name>/SystemStructure.ssd``)."""
    written = []
    for name in scenario_names():
        trajectory, controller = name.rsplit("_", 1)
        target = folder / name / SSD_FILE
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(scenario_xml(trajectory, controller))
        written.append(target)
    return written
