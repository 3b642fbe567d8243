"""Tables of metrics as Markdown, the way the reports print them."""

from __future__ import annotations

import pandas as pd

from stewart_fmu.cosim.metrics import SETTLING_BAND_M
from stewart_fmu.describe.render import markdown_table as rows_as_markdown


def _cell(column: str, value: object) -> str:
    if isinstance(value, float) and not pd.isna(value):
        return f"{value:.3g}"
    if isinstance(value, str):
        return value
    return f"not within {SETTLING_BAND_M * 1e3:g} mm" if column.startswith("settling") else "-"


def markdown_table(table: pd.DataFrame) -> str:
    """A table as Markdown, numbers to three significant digits (a missing settling time says why)."""
    rows = [[_cell(column, value) for column, value in row.items()] for _, row in table.iterrows()]
    return rows_as_markdown(list(table.columns), rows) + "\n"
