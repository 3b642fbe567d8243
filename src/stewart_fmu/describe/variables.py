"""An FMU's variables as rows (name, causality, variability, type, unit, start, range, description)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from stewart_fmu.cosim.components import read_description

GROUPS = ("input", "output", "parameter", "calculatedParameter", "structuralParameter", "local", "independent")
"""The causalities in the order a reader looks for them: what to connect, then what to set."""


@dataclass(frozen=True)
class VariableRow:
    """One variable of an FMU, every field as text (empty where the FMU declares nothing)."""

    name: str
    causality: str
    variability: str
    type: str
    unit: str
    start: str
    range: str
    description: str


@dataclass(frozen=True)
class FmuSummary:
    """An FMU's identity and its variables, grouped by causality in :data:`GROUPS` order."""

    file: str
    model_name: str
    fmi_version: str
    description: str
    platforms: tuple[str, ...]
    variables: tuple[VariableRow, ...]

    def groups(self) -> dict[str, list[VariableRow]]:
        """The variables by causality, empty groups left out."""
        grouped: dict[str, list[VariableRow]] = {}
        for causality in GROUPS:
            rows = [row for row in self.variables if row.causality == causality]
            if rows:
                grouped[causality] = rows
        return grouped

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return {**asdict(self), "variables": [asdict(row) for row in self.variables]}


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def _unit(variable: Any) -> str:
    declared = getattr(variable, "declaredType", None)
    return _text(getattr(variable, "unit", None) or getattr(declared, "unit", None))


def _range(variable: Any) -> str:
    low, high = _text(getattr(variable, "min", None)), _text(getattr(variable, "max", None))
    if not low and not high:
        return ""
    return f"[{low or '-inf'}, {high or 'inf'}]"


def _row(variable: Any) -> VariableRow:
    return VariableRow(
        name=variable.name,
        causality=_text(variable.causality) or "local",
        variability=_text(variable.variability),
        type=_text(variable.type),
        unit=_unit(variable),
        start=_text(variable.start),
        range=_range(variable),
        description=_text(variable.description),
    )


def _platforms(fmu: Path) -> tuple[str, ...]:
    """The ``binaries/<platform>`` folders the archive has (fmpy's reading of them)."""
    from fmpy import supported_platforms

    return tuple(sorted(supported_platforms(str(fmu))))


def summarize_fmu(fmu: Path) -> FmuSummary:
    """Read ``fmu``'s model description (within the unpacking bounds) into a summary.

    Raises
    ------
    ArchiveError
        Not an FMU fmpy can read; the reason in one line.

    """
    description = read_description(fmu)
    return FmuSummary(
        file=Path(fmu).name,
        model_name=description.modelName,
        fmi_version=description.fmiVersion,
        description=_text(description.description),
        platforms=_platforms(fmu),
        variables=tuple(_row(v) for v in description.modelVariables),
    )
