"""Reading a scenario: a folder with a plain SSP 1.0 ``SystemStructure.ssd`` (docs/contract.md section 7).

:func:`load_scenario` reads any such SSD with fmpy's reader (which validates it against the
SSP schema) and adds what that reader leaves out: the ``DefaultExperiment`` (start and stop
time, and the step from the ``osp:FixedStepAlgorithm`` annotation that libcosim reads too) and
the parameter values typed. Nothing here knows the project's own scenarios
(:mod:`stewart_fmu.studies.catalogue`).
"""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from fmpy.ssp.ssd import read_ssd

from stewart_fmu.errors import FMI_INTEGER_RANGE, StewartError

SSD_FILE = "SystemStructure.ssd"
MAX_STEPS = 5_000_000
"""Most steps one run may take: 14 h at 0.01 s; a 20 s scenario's results hold 2000 rows."""
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "sf": "https://stewart-fmu.org/SSP/Annotations",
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
    parameter_types: dict[str, str] = field(default_factory=dict)
    """The SSP type of each binding (``Real``, ``Integer``, ``Boolean``, ``String``, ``Enumeration``)."""

    def bind(self, name: str, value: Any) -> None:
        """Bind parameter ``name`` to ``value``, typed as SSP types a Python value (:func:`value_type`)."""
        self.parameters[name] = value
        self.parameter_types[name] = value_type(value)


def value_type(value: Any) -> str:
    """The SSP type of a Python value: ``Boolean``, ``Integer``, ``String``, else ``Real``."""
    return {bool: "Boolean", int: "Integer", str: "String"}.get(type(value), "Real")


def value_text(value: Any) -> str:
    """A parameter value as SSP and FMI XML write it (``true``/``false`` for booleans)."""
    return str(value).lower() if isinstance(value, bool) else str(value)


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
    algorithm: str | None = None
    """The step order the scenario is meant for (``gauss-seidel`` or ``jacobi``), None where it names none."""

    def step_order(self, algorithm: str | None = None) -> str:
        """The step order a run uses: ``algorithm`` when given, else the scenario's, else Gauss-Seidel."""
        return algorithm or self.algorithm or "gauss-seidel"

    def steps_until(self, stop_time: float | None = None) -> int:
        """Number of steps from the start to ``stop_time`` (s; the scenario's by default).

        Raises
        ------
        ScenarioError
            The stop time is not a whole number (at least one) of steps after the start, or
            more than :data:`MAX_STEPS` of them.

        """
        stop = self.stop_time if stop_time is None else float(stop_time)
        if not math.isfinite(stop):
            raise ScenarioError(f"stop time = {stop:g} s is out of range; allowed: a finite time after the start")
        count = (stop - self.start_time) / self.step_size
        if count > MAX_STEPS:  # (infinite when the step is tiny)
            raise ScenarioError(
                f"stop time = {stop:g} s is {count:.3g} steps of {self.step_size:g} s; allowed at most "
                f"{MAX_STEPS} steps in one run (their results are kept in memory): run it in parts"
            )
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
                    f"(build them with `stewart-fmu build-fmus --out {component.source.parent}`)"
                )

    def component(self, name: str) -> ComponentSpec | None:
        """The component called ``name``, or None."""
        return next((c for c in self.components if c.name == name), None)


def _typed(kind: str | None, value: str | None, where: str) -> Any:
    try:
        if kind == "Real":
            return float(value)
        if kind in ("Integer", "Enumeration"):
            number = int(value)
            low, high = FMI_INTEGER_RANGE
            if not low <= number <= high:
                raise ScenarioError(f"{where}: {value} is out of range for an {kind}; allowed [{low}, {high}]")
            return number
        if kind == "Boolean":
            if value not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return value in ("true", "1")
        return str(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: {value!r} is not a valid {kind} value") from None


def _experiment(root: ElementTree.Element, where: str) -> tuple[float, float, float]:
    experiment = root.find("ssd:DefaultExperiment", NAMESPACES)
    if experiment is None:
        raise ScenarioError(f"{where}: no DefaultExperiment (it gives the start and stop time)")
    algorithm = experiment.find(".//osp:FixedStepAlgorithm", NAMESPACES)
    if algorithm is None or algorithm.get("baseStepSize") is None:
        raise ScenarioError(f"{where}: no osp:FixedStepAlgorithm baseStepSize annotation in its DefaultExperiment")
    try:
        start = float(experiment.get("startTime", "0"))
        stop = float(experiment.get("stopTime"))
        step = float(algorithm.get("baseStepSize"))
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: DefaultExperiment needs numeric startTime, stopTime and baseStepSize") from None
    if not all(math.isfinite(v) for v in (start, stop, step)) or not step > 0 or not stop > start:
        raise ScenarioError(f"{where}: needs baseStepSize > 0 and stopTime > startTime (got {step}, {start}, {stop})")
    return start, stop, step


def _intended_algorithm(root: ElementTree.Element) -> str | None:
    """The step order named by the project's DefaultExperiment annotation, if any."""
    master = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/sf:Master", NAMESPACES)
    return None if master is None else master.get("algorithm")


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
        raise ScenarioError(
            f"{path}: not found (a scenario is a folder holding {SSD_FILE}; `stewart-fmu init DIR` writes "
            "the project's scenarios with their FMUs, `stewart-fmu write-scenarios` the scenarios alone)"
        )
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
                    spec.parameter_types[parameter.name] = parameter.type
        components.append(spec)
    names = [c.name for c in components]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ScenarioError(f"{path}: component name {repeated[0]!r} is used by {names.count(repeated[0])} components")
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
    sources: dict[tuple[str, str], Connection] = {}
    for connection in connections:  # one value per input: a second connection would silently win
        end = (connection.end_element, connection.end_connector)
        if end in sources:
            first = sources[end]
            raise ScenarioError(
                f"{path}: input {'.'.join(end)} has two connections, from "
                f"{first.start_element}.{first.start_connector} and "
                f"{connection.start_element}.{connection.start_connector}; connect each input once"
            )
        sources[end] = connection
    algorithm = _intended_algorithm(root)
    return Scenario(ssd.system.name or folder.name, folder, components, connections, start, stop, step, algorithm)


def scenario_inputs(scenario: Scenario) -> list[Path]:
    """The files a scenario is read from: its SSD and its components' FMUs (what no output may replace)."""
    return [scenario.folder / SSD_FILE, *(component.source for component in scenario.components)]


def swap_fmus(scenario: Scenario, fmus: dict[str, Path]) -> None:
    """Use other FMU files for some components (``{component: path}``), checked to exist."""
    for name, path in fmus.items():
        component = scenario.component(name)
        if component is None:
            names = ", ".join(c.name for c in scenario.components)
            raise ScenarioError(f"--fmu {name}=...: scenario {scenario.name} has no component {name!r}; it has {names}")
        if not Path(path).is_file():
            raise ScenarioError(f"--fmu {name}={path}: no such FMU file")
        component.source = Path(path).resolve()
