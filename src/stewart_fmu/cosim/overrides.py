"""``--set COMPONENT.VARIABLE=VALUE``: parameter values from the command line, typed as the FMU declares them.

A value set here is bound as an SSD binding would bind it: the component must be in the
scenario, the variable a parameter of its FMU, the text a value of the parameter's type; the
FMU then checks its range when it is initialized, with its own message.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

from stewart_fmu.cosim.components import describe_component
from stewart_fmu.cosim.fmi3_slave import fmi2_type
from stewart_fmu.cosim.ssp import Scenario, ScenarioError

_BOOLEANS = {"true": True, "1": True, "false": False, "0": False}


def parse_settings(texts: Iterable[str]) -> dict[str, str]:
    """``{"component.variable": "value text"}`` from ``COMPONENT.VARIABLE=VALUE`` texts.

    Raises
    ------
    ScenarioError
        A text without ``=`` or without a component before the variable, or one key twice.

    """
    settings: dict[str, str] = {}
    for text in texts:
        key, equals, value = text.partition("=")
        component, dot, variable = key.strip().partition(".")
        if not (equals and dot and component and variable):
            raise ScenarioError(f"--set {text}: allowed: COMPONENT.VARIABLE=VALUE, for example controller.Q_x=2e5")
        if key.strip() in settings:
            raise ScenarioError(f"--set {key.strip()} is given twice; set each parameter once")
        settings[key.strip()] = value.strip()
    return settings


def typed_value(key: str, kind: str, text: str) -> Any:
    """``text`` as a value of the FMI type ``kind`` (``Real``, ``Integer``, ``Boolean``, ``String``).

    Raises
    ------
    ScenarioError
        The text is no value of that type.

    """
    try:
        if kind in ("Real", "Float64"):
            return float(text)
        if kind in ("Integer", "Int32", "Enumeration"):
            number = float(text)
            if number.is_integer() and abs(number) < 2**31:
                return int(number)
        elif kind == "Boolean" and text.lower() in _BOOLEANS:
            return _BOOLEANS[text.lower()]
        elif kind == "String":
            return text
    except ValueError:
        pass
    allowed = {"Boolean": "true or false", "String": "a text"}.get(kind, f"a number of type {kind}")
    if kind in ("Integer", "Int32", "Enumeration"):
        allowed = f"a whole number within +-{2**31 - 1} ({kind})"
    raise ScenarioError(f"--set {key}={text}: not a value of its type; allowed: {allowed}")


def apply_settings(scenario: Scenario, settings: Mapping[str, str]) -> None:
    """Bind each ``component.variable`` of ``settings`` in ``scenario``, typed as its FMU declares it.

    Raises
    ------
    ScenarioError
        An unknown component, a variable that is no parameter of its FMU, or a value of the
        wrong type; one line naming it and what is allowed.

    """
    for key, text in settings.items():
        component_name, variable = key.split(".", 1)
        spec = scenario.component(component_name)
        if spec is None:
            names = ", ".join(c.name for c in scenario.components)
            raise ScenarioError(
                f"--set {key}: scenario {scenario.name} has no component {component_name!r}; it has {names}"
            )
        variables = describe_component(scenario, dataclasses.replace(spec, connectors=[]))
        declared = variables.get(variable)
        if declared is None or declared.causality != "parameter":
            parameters = sorted(n for n, v in variables.items() if v.causality == "parameter")
            raise ScenarioError(
                f"--set {key}: {spec.source.name} has no parameter {variable!r}; it has: {', '.join(parameters[:60])}"
            )
        value = typed_value(key, fmi2_type(declared.type), text)
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"--set {key}={text}: allowed: a finite number")
        spec.bind(variable, value)
