"""Checking a sweep against its scenarios and FMUs before anything runs.

Every varied ``component.variable`` must name a component of each base scenario and a
parameter of its FMU; its values are converted to the parameter's type (a ``linspace`` of
whole numbers for an Integer), and the smallest and largest value of each (every value, for
a Boolean or String) is set into a fresh instance of the FMU, with the scenario's own
bindings, and initialized: the FMU itself says whether the value is in its range, with its
own message, so that a bad sweep fails in one line instead of in a thousand runs.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

from stewart_fmu.cosim.components import describe_component
from stewart_fmu.cosim.host import FMICallException, FmuHost
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.overrides import typed_value
from stewart_fmu.cosim.ssp import ScenarioError, load_scenario
from stewart_fmu.sweep.spec import Run, Sweep, SweepError


def _typed(key: str, kind: str, value: Any) -> Any:
    """``value`` as a value of the FMI type ``kind``, or a SweepError."""
    if kind == "Real" and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if kind == "Integer" and isinstance(value, int | float) and not isinstance(value, bool):
        if float(value).is_integer() and abs(value) < 2**31:
            return int(value)
    if kind == "Boolean" and isinstance(value, bool):
        return value
    if kind == "String" and isinstance(value, str):
        return value
    raise SweepError(
        f"{key} = {value!r} is not a value of its type; allowed: {'an' if kind[0] in 'IE' else 'a'} {kind}"
    )


def _value(sweep: Sweep, key: str, kind: str, value: Any) -> Any:
    """A run's value typed: a ``--set`` text as the command line types it, a sweep file's value as TOML gave it."""
    if key in sweep.fixed:
        try:
            return typed_value(key, kind, value)
        except ScenarioError as error:
            raise SweepError(str(error)) from None
    return _typed(key, kind, value)


def _extremes(values: list[Any]) -> list[Any]:
    numbers = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if numbers and len(numbers) == len(values):
        return sorted({min(numbers), max(numbers)})
    return list(dict.fromkeys(values))


def _try_initialize(fmu: Path, name: str, bindings: dict[str, Any], key: str, value: Any) -> None:
    host = FmuHost(fmu, f"sweep_check_{name}")
    try:
        host.enter_initialization(**{**bindings, key.split(".", 1)[1]: value})
        host.slave.exitInitializationMode()
    except FMICallException:
        logged = "; ".join(host.errors()) or "fmi2Error"
        raise SweepError(f"{key} = {value!r} is refused by {fmu.name}: {logged}") from None
    finally:
        unzip = host.unzip_dir
        host.close()
        shutil.rmtree(unzip, ignore_errors=True)


def check_sweep(sweep: Sweep) -> Sweep:
    """The sweep with its values typed as its FMUs declare them (raises :class:`SweepError`)."""
    typed_runs: list[Run] = []
    for folder in sweep.scenarios:
        try:
            scenario = load_scenario(folder)
            scenario.steps_until(sweep.stop_time)  # checked once here, not by every run failing on it
            if sweep.native:  # (the twins checked here, too, and their parameters checked on them)
                use_native_twins(scenario)
        except ScenarioError as error:
            raise SweepError(f"scenario {Path(folder).name}: {error}") from None
        kinds: dict[str, str] = {}
        for key in [*sweep.fixed, *sweep.parameters]:
            component_name, variable = key.split(".")
            spec = scenario.component(component_name)
            if spec is None:
                names = ", ".join(c.name for c in scenario.components)
                raise SweepError(f"{key}: scenario {scenario.name} has no component {component_name!r}; it has {names}")
            try:
                variables = describe_component(scenario, dataclasses.replace(spec, connectors=[]))
            except ScenarioError as error:
                raise SweepError(str(error)) from None
            declared = variables.get(variable)
            if declared is None or declared.causality != "parameter":
                parameters = sorted(n for n, v in variables.items() if v.causality == "parameter")
                raise SweepError(
                    f"{key}: {spec.source.name} has no parameter {variable!r}; it has: {', '.join(parameters[:40])}"
                )
            kinds[key] = declared.type
        runs = [
            Run(folder, tuple((k, _value(sweep, k, kinds[k], v)) for k, v in run.values), run.index, run.native)
            for run in sweep.runs
            if run.scenario == folder
        ]
        for key in [*sweep.fixed, *sweep.parameters]:
            component_name = key.split(".")[0]
            spec = scenario.component(component_name)
            for value in _extremes([dict(run.values)[key] for run in runs]):
                _try_initialize(spec.source, component_name, spec.parameters, key, value)
        typed_runs += runs
    return dataclasses.replace(sweep, runs=sorted(typed_runs, key=lambda r: r.index))
