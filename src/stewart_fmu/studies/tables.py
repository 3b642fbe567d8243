"""Tables of metrics as Markdown, the way the reports print them."""

from __future__ import annotations

import pandas as pd

from stewart_fmu.cosim.metrics import SETTLING_BAND_M


def _cell(column: str, value: object) -> str:
    if isinstance(value, float) and not pd.isna(value):
        return f"{value:.3g}"
    if isinstance(value, str):
        return value
    return f"not within {SETTLING_BAND_M * 1e3:g} mm" if column.startswith("settling") else "-"


def markdown_table(table: pd.DataFrame) -> str:
    """A table as Markdown, numbers to three significant digits (a missing settling time says why)."""
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "|".join("---" for _ in table.columns) + "|"]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(_cell(column, value) for column, value in row.items()) + " |")
    return "\n".join(lines) + "\n"
