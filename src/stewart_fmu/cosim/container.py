"""A whole scenario as one FMU: fmpy's container FMU, so that any FMI host (and ``fmpy simulate``) runs it.

fmpy 0.3.32's container writer needs two corrections, both measured: it writes
``"variableType": "Real"`` for connections, which its own runtime rejects (it wants
``Float64``), and its runtime reserves value reference 0 for time, so the container's first
variable is a placeholder called ``time``. Every output that the scenario records becomes a
container output ``<component>.<variable>``; the scenario's parameter bindings become the
container's parameters, with the bound values as their start values. The model description
declares the units it uses and lists every output as an output and an initial unknown (with
no dependencies given: each may depend on every parameter), so that ``fmpy validate`` finds no
problem and ``simulate_fmu`` runs it as it is.
"""

from __future__ import annotations

import json
import tempfile
import uuid
import zipfile
from pathlib import Path

from fmpy import supported_platforms
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Configuration, Connection
from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unit, Unknown

from stewart_fmu.cosim.components import describe_component, read_description
from stewart_fmu.cosim.ssp import ScenarioError, load_scenario, scenario_inputs, value_text
from stewart_fmu.files import atomic_path, refuse_overwriting

_CONFIG = "resources/container.json"


def _container_variable(name: str, source: ModelVariable, causality: str, start: object = None) -> ModelVariable:
    variable = ModelVariable(name=name, type=source.type, causality=causality, description=source.description)
    variable.variability = "fixed" if causality == "parameter" else source.variability
    variable.initial = "exact" if causality == "parameter" else None
    variable.unit = source.unit
    if start is not None:
        variable.start = value_text(start)
    return variable


def common_platforms(fmus: list[Path]) -> set[str]:
    """The platforms (fmpy's names: ``linux64``, ``win64``, ``darwin64``) every FMU of ``fmus`` has a binary for.

    Raises
    ------
    ScenarioError
        They share none: a container could run nowhere.

    """
    shared = set.intersection(*({p for p in supported_platforms(str(fmu)) if p != "c-code"} for fmu in fmus))
    if not shared:
        raise ScenarioError(f"{', '.join(f.name for f in fmus)}: no platform has a binary of every one")
    return shared


def _binary_platform(member: str) -> str | None:
    """The platform folder a member of the archive is in (``binaries/<platform>/...``), or None."""
    parts = member.split("/")
    return parts[1] if len(parts) > 2 and parts[0] == "binaries" and parts[1] else None


def export_container(folder: Path, output: Path) -> Path:
    """Write the scenario in ``folder`` as one co-simulation FMU at ``output``."""
    scenario = load_scenario(folder)
    scenario.require_fmus()
    refuse_overwriting(output, scenario_inputs(scenario))
    components, variables = {}, {}
    for spec in scenario.components:
        variables[spec.name] = describe_component(scenario, spec)  # readable, bindings of the right type
        description = read_description(spec.source)
        components[spec.name] = Component(name=spec.name, filename=spec.source, modelDescription=description)

    placeholder = ModelVariable(name="time", type="Real", causality="local", description="Reserved by fmpy's runtime")
    placeholder.variability = "continuous"
    # The placeholder takes value reference 0; the runtime maps reference k to the k-th mapping.
    model_variables, mappings = [placeholder], {}
    for spec in scenario.components:
        for name, value in spec.parameters.items():
            source = variables[spec.name][name]
            exposed = _container_variable(f"{spec.name}.{name}", source, "parameter", value)
            model_variables.append(exposed)
            mappings[exposed] = [(components[spec.name], source)]
        for connector in spec.connectors:
            if connector.kind == "output":
                source = variables[spec.name][connector.name]
                exposed = _container_variable(f"{spec.name}.{connector.name}", source, "output")
                model_variables.append(exposed)
                mappings[exposed] = [(components[spec.name], source)]

    grouped: dict[tuple[str, str], Connection] = {}
    for c in scenario.connections:
        key = (c.start_element, c.end_element)
        if key not in grouped:
            grouped[key] = Connection(components[c.start_element], [], components[c.end_element], [])
        grouped[key].startConnectors.append(variables[c.start_element][c.start_connector])
        grouped[key].endConnectors.append(variables[c.end_element][c.end_connector])

    outputs = [v for v in model_variables if v.causality == "output"]
    units = sorted({v.unit for v in model_variables if v.unit})
    description = ModelDescription(
        fmiVersion="2.0",
        modelName=scenario.name,
        instantiationToken=f"{{{uuid.uuid4()}}}",
        description=f"Scenario {scenario.name} (stewart-fmu) as one FMU",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=scenario.step_size),
        defaultExperiment=DefaultExperiment(
            startTime=str(scenario.start_time), stopTime=str(scenario.stop_time), stepSize=str(scenario.step_size)
        ),
        modelVariables=model_variables,
        unitDefinitions=[Unit(name=unit) for unit in units],
        outputs=[Unknown(variable=v) for v in outputs],
        initialUnknowns=[Unknown(variable=v) for v in outputs],
    )
    configuration = Configuration(
        parallelDoStep=False,
        modelDescription=description,
        components=list(components.values()),
        connections=list(grouped.values()),
        variableMappings=mappings,
    )
    platforms = common_platforms([spec.source for spec in scenario.components])
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_container_") as temp:
        raw = Path(temp) / "raw.fmu"
        unzipped = Path(temp) / "unzipped"
        unzipped.mkdir()  # fmpy removes and re-creates it
        create_container_fmu(configuration, unzipped, raw)
        with (
            atomic_path(output) as written,
            zipfile.ZipFile(raw) as source,
            zipfile.ZipFile(written, "w", zipfile.ZIP_DEFLATED) as target,
        ):
            for item in source.infolist():
                if _binary_platform(item.filename) not in (None, *platforms):
                    continue  # fmpy's runtime for a platform some inner FMU has no binary for
                data = source.read(item)
                if item.filename == _CONFIG:
                    config = json.loads(data)
                    for connection in config["connections"]:  # fmpy writes "Real"; its runtime wants Float64
                        connection["variableType"] = {"Real": "Float64", "Integer": "Int32"}.get(
                            connection["variableType"], connection["variableType"]
                        )
                    data = json.dumps(config, indent=2).encode()
                target.writestr(item, data)
    return output
