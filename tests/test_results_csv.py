"""A results table is written as pandas would write it, and reads back to the same bits.

``results_csv`` writes a table of floats itself (for speed): its text must be pandas' own for
every kind of float (NaN, infinities, -0.0, subnormals, whole numbers, any magnitude) and for
column names that need quoting, and reading it back must give every number exactly.
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd

from stewart_fmu.cosim.results_folder import results_csv


def _awkward_floats(rows: int) -> pd.DataFrame:
    rng = np.random.default_rng(24)
    values = rng.standard_normal((rows, 8)) * 10.0 ** rng.integers(-320, 300, (rows, 8))
    values[::7, 1] = np.nan
    values[::11, 2] = np.inf
    values[::13, 3] = -np.inf
    values[::5, 4] = -0.0
    values[:, 5] = rng.integers(-(10**6), 10**6, rows).astype(float)  # whole numbers
    values[:, 6] = 5e-324 * rng.integers(1, 100, rows)  # subnormals
    values[:, 7] = np.round(100 * rng.standard_normal(rows), 3)  # a few decimals, as a time column has
    return pd.DataFrame(values, columns=["time", "a.x", "b,c", 'quoted "name"', "d", "e", "f", "g"])


def test_a_float_table_is_written_as_pandas_writes_it_and_reads_back_exactly() -> None:
    frame = _awkward_floats(3000)
    text = results_csv(frame)
    assert text == frame.to_csv(index=False)
    assert results_csv(frame.iloc[:40], header=False) == frame.iloc[:40].to_csv(index=False, header=False)
    back = pd.read_csv(io.StringIO(text))
    assert list(back.columns) == list(frame.columns)
    for column in frame.columns:
        written, read = frame[column].to_numpy(), back[column].to_numpy(dtype=float)
        assert np.array_equal(written, read, equal_nan=True), column
        assert np.array_equal(np.signbit(written), np.signbit(read)), column  # -0.0 stays -0.0


def test_an_empty_or_mixed_table_is_still_pandas_text() -> None:
    empty = _awkward_floats(0)
    assert results_csv(empty) == empty.to_csv(index=False)
    mixed = pd.DataFrame({"time": [0.0, 0.01], "status": [0, 1], "name": ["a", "b,c"]})
    assert results_csv(mixed) == mixed.to_csv(index=False)
