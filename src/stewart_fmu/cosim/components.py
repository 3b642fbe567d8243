"""A scenario component's FMU, checked as every engine must before running it.

It must be readable, have the variables the scenario names, and be bound with values of
their own type.

The master, the libcosim engine and the container export all read components through
:func:`describe_component`, so a binding of the wrong type (a Boolean ``true`` for the Real
``m_platform``, a Real ``10.9`` for the Integer ``horizon``) is refused with the same line
everywhere instead of being converted by one engine and ignored by another.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from stewart_fmu.cosim.fmi3_slave import fmi2_type
from stewart_fmu.cosim.ssp import ComponentSpec, Scenario, ScenarioError
from stewart_fmu.cosim.unpacking import ArchiveError, check_archive

KEPT_DESCRIPTIONS = 64
"""Most FMU descriptions a process keeps (the least recently read go first)."""
_FMI_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
"""SSP's parameter types, named as FMI 2.0 names the variable types."""
_NUMERIC = ("Real", "Integer", "Enumeration", "Boolean", "Float64", "Int32")
"""The types recorded in the results: FMI 2.0's numeric ones and Boolean, and FMI 3.0's Float64
and Int32 (the native FMI 3.0 plant's, in an engine that runs FMI 3.0)."""


def read_description(fmu: Path) -> ModelDescription:
    """An FMU's model description, read by fmpy once the archive is within the unpacking bounds.

    A run reads each FMU's description several times (the checks, the host, the bounds of the
    plots), and a sweep once more each run: the description of a file read before is kept, by
    its path as given, its device and inode, size and modification time, so that a rebuilt FMU
    is read again. The kept description is shared: read it, never change it.

    Raises
    ------
    ArchiveError
        Not a ZIP archive, beyond the bounds, no ``modelDescription.xml``, or one fmpy refuses
        (no GUID, an FMI version it does not read, a schema error); the reason in one line.

    """
    try:
        status = Path(fmu).stat()
    except OSError:
        return _read_description(Path(fmu))  # (it says why it cannot be read)
    return _kept_description(str(fmu), (status.st_dev, status.st_ino, status.st_size, status.st_mtime_ns))


@functools.lru_cache(maxsize=KEPT_DESCRIPTIONS)
def _kept_description(path: str, identity: tuple[int, int, int, int]) -> ModelDescription:
    """:func:`_read_description` of the file ``path`` as it is (``identity``: device, inode, bytes, ns modified)."""
    return _read_description(Path(path))


def _read_description(fmu: Path) -> ModelDescription:
    check_archive(fmu)  # before fmpy reads any of it
    try:
        return read_model_description(str(fmu))
    except Exception as error:  # noqa: BLE001 - fmpy raises Exception, ValidationError, KeyError, lxml's errors
        lines = [line.strip() for line in str(error).splitlines() if line.strip()] or [type(error).__name__]
        detail = lines[1] if len(lines) > 1 and lines[0].lower().startswith("failed to validate") else lines[0]
        raise ArchiveError(fmu, detail) from None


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
        description = read_description(spec.source)
    except ArchiveError as error:
        raise ScenarioError(f"scenario {scenario.name}: {spec.source} is not a valid FMU ({error.reason})") from None
    variables = {v.name: v for v in description.modelVariables}
    for name in [c.name for c in spec.connectors] + list(spec.parameters):
        if name not in variables:
            raise ScenarioError(
                f"scenario {scenario.name}: component {spec.name!r} ({spec.source.name}) has no variable "
                f"{name!r}; it has: {', '.join(sorted(v for v in variables if len(v) < 20)[:40])}"
            )
    for name, kind in spec.parameter_types.items():
        declared = fmi2_type(variables[name].type)  # (FMI 3.0's Float64 is bound as SSP's Real)
        if kind not in _FMI_TYPES or kind != declared:
            raise ScenarioError(
                f"scenario {scenario.name}: {spec.name}.{name} is a {declared} parameter, but the SSD binds "
                f"a {kind} ({spec.parameters[name]!r}); bind it as <ssv:{declared}>"
            )
    return variables
