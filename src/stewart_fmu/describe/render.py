"""FMU and scenario summaries as aligned text (a terminal) or Markdown (the docs)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import astuple

from stewart_fmu.describe.scenario import ScenarioSummary
from stewart_fmu.describe.variables import FmuSummary, VariableRow

COLUMNS = ("name", "causality", "variability", "type", "unit", "start", "range", "description")
"""The columns of a variable table (a group's causality repeats in each row of the text table)."""
GROUP_TITLES = {
    "input": "Inputs",
    "output": "Outputs",
    "parameter": "Parameters",
    "calculatedParameter": "Calculated parameters",
    "structuralParameter": "Structural parameters",
    "local": "Local variables",
    "independent": "Independent variable",
}


def _cells(row: VariableRow) -> list[str]:
    return [str(cell) for cell in astuple(row)]


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Columns padded to their widest cell; the last column is not padded."""
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows, strict=True)]
    lines = []
    for cells in (header, *rows):
        padded = [str(cell).ljust(width) for cell, width in zip(cells[:-1], widths, strict=False)]
        lines.append("  ".join([*padded, str(cells[-1])]).rstrip())
    return "\n".join(lines)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table (``|`` in a cell escaped)."""

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(cell).replace("|", "\\|") for cell in cells) + " |"

    return "\n".join([line(header), line(["---"] * len(header)), *(line(row) for row in rows)])


def _fmu_heading(summary: FmuSummary) -> str:
    platforms = ", ".join(summary.platforms) or "none"
    return (
        f"{summary.file}: {summary.model_name}, FMI {summary.fmi_version}, "
        f"{len(summary.variables)} variables, binaries for {platforms}"
    )


def fmu_text(summary: FmuSummary) -> str:
    """The FMU's variables for a terminal, one table per causality."""
    parts = [_fmu_heading(summary)]
    if summary.description:
        parts.append(summary.description)
    for causality, rows in summary.groups().items():
        parts.append(f"\n{GROUP_TITLES[causality]} ({len(rows)})")
        parts.append(text_table(COLUMNS, [_cells(row) for row in rows]))
    return "\n".join(parts)


def fmu_markdown(summary: FmuSummary, heading: str = "###") -> str:
    """The FMU's variables as Markdown: a heading, then a table per causality."""
    parts = [f"{heading} {summary.model_name} (`{summary.file}`)", "", summary.description, ""]
    for causality, rows in summary.groups().items():
        parts += [f"**{GROUP_TITLES[causality]}** ({len(rows)})", ""]
        parts += [markdown_table(COLUMNS, [_cells(row) for row in rows]), ""]
    return "\n".join(parts)


def scenario_text(summary: ScenarioSummary) -> str:
    """The scenario's experiment, components with their bindings, and connections."""
    parts = [
        f"{summary.name}: {summary.start_time_s:g} to {summary.stop_time_s:g} s in steps of "
        f"{summary.step_size_s:g} s, {summary.step_order} order",
        f"\nComponents ({len(summary.components)})",
        text_table(("name", "FMU"), [(c.name, c.fmu) for c in summary.components]),
    ]
    bindings = [(f"{c.name}.{name}", value) for c in summary.components for name, value in c.bindings.items()]
    parts += [f"\nBindings ({len(bindings)})"]
    parts += [text_table(("variable", "value"), bindings)] if bindings else ["(none)"]
    parts += [f"\nConnections ({len(summary.connections)})", *summary.connections]
    return "\n".join(parts)
