"""A scenario's components, bindings, connections and experiment, as plain data."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from stewart_fmu.cosim.ssp import Scenario, value_text


@dataclass(frozen=True)
class ComponentRow:
    """One component: its name, its FMU file and the parameter values the scenario binds."""

    name: str
    fmu: str
    bindings: dict[str, str]


@dataclass(frozen=True)
class ScenarioSummary:
    """What ``stewart-fmu info SCENARIO`` shows."""

    name: str
    start_time_s: float
    stop_time_s: float
    step_size_s: float
    step_order: str
    components: tuple[ComponentRow, ...]
    connections: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return asdict(self)


def summarize_scenario(scenario: Scenario) -> ScenarioSummary:
    """The summary of a loaded scenario (nothing is run, no FMU opened)."""
    return ScenarioSummary(
        name=scenario.name,
        start_time_s=scenario.start_time,
        stop_time_s=scenario.stop_time,
        step_size_s=scenario.step_size,
        step_order=scenario.step_order(),
        components=tuple(
            ComponentRow(
                spec.name,
                str(Path(spec.source)),
                {name: value_text(value) for name, value in spec.parameters.items()},
            )
            for spec in scenario.components
        ),
        connections=tuple(
            f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}" for c in scenario.connections
        ),
    )
