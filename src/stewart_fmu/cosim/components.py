"""A scenario component's FMU, checked as every engine must before running it.

It must be readable, have the variables the scenario names, and be bound with values of
their own type.

The master, the libcosim engine and the container export all read components through
:func:`describe_component`, so a binding of the wrong type (a Boolean ``true`` for the Real
``m_platform``, a Real ``10.9`` for the Integer ``horizon``) is refused with the same line
everywhere instead of being converted by one engine and ignored by another.
"""

from __future__ import annotations

import zipfile
from typing import Any

from fmpy import read_model_description

from stewart_fmu.cosim.ssp import ComponentSpec, Scenario, ScenarioError

_FMI_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
"""SSP's parameter types, named as FMI 2.0 names the variable types."""
_NUMERIC = ("Real", "Integer", "Enumeration", "Boolean", "Float64", "Int32")
"""The types recorded in the results: FMI 2.0's numeric ones and Boolean, and FMI 3.0's Float64
and Int32 (the native FMI 3.0 plant's, in an engine that runs FMI 3.0)."""


def recorded_connectors(spec: ComponentSpec, variables: dict[str, Any]) -> list[str]:
    """The component's connectors that go into the results: its numeric inputs and outputs, in SSD order."""
    return [c.name for c in spec.connectors if c.kind in ("input", "output") and variables[c.name].type in _NUMERIC]


def describe_component(scenario: Scenario, spec: ComponentSpec) -> dict[str, Any]:
    """The component's FMU variables by name, checked against the scenario.

    Raises
    ------
    ScenarioError
        The FMU is not a readable FMU (no ``modelDescription.xml``, not a zip archive), a
        connector or binding names a variable the FMU does not have, or a binding's type is
        not the variable's.

    """
    try:
        description = read_model_description(str(spec.source))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError, SyntaxError) as error:
        detail = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ScenarioError(f"scenario {scenario.name}: {spec.source} is not a valid FMU ({detail})") from None
    variables = {v.name: v for v in description.modelVariables}
    for name in [c.name for c in spec.connectors] + list(spec.parameters):
        if name not in variables:
            raise ScenarioError(
                f"scenario {scenario.name}: component {spec.name!r} ({spec.source.name}) has no variable "
                f"{name!r}; it has: {', '.join(sorted(v for v in variables if len(v) < 20)[:40])}"
            )
    for name, kind in spec.parameter_types.items():
        declared = variables[name].type
        if kind not in _FMI_TYPES or kind != declared:
            raise ScenarioError(
                f"scenario {scenario.name}: {spec.name}.{name} is a {declared} parameter, but the SSD binds "
                f"a {kind} ({spec.parameters[name]!r}); bind it as <ssv:{declared}>"
            )
    return variables
