"""The folder a run writes into (``--out``): locked while it runs, every file written atomically.

A run holds an exclusive lock on ``DIR/.stewart-fmu.lock``, so a second run into the same
folder is refused instead of overwriting the first. ``results.csv`` is streamed, block by
block as the master makes the rows, into ``results.csv.partial`` and renamed into place when
the run ends (also when it fails or is interrupted): a ``results.csv`` is never cut mid-line;
a killed run, or one whose disk filled up, leaves its rows in the ``.partial`` file. JSON files are written to a
temporary name and renamed, with non-finite numbers as ``null`` (strict JSON).
"""

from __future__ import annotations

import fcntl
import json
import math
import os
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from stewart_fmu.cosim.ssp import ScenarioError
from stewart_fmu.files import write_text_atomically

LOCK_FILE = ".stewart-fmu.lock"
REPORT_FILE = "report.html"
"""The interactive report a run, a comparison or a sweep writes into its folder."""
FLOAT_FORMAT = None
"""Numbers as Python's ``repr`` writes them: the shortest text that reads back as the same float
(pandas 3 reads it back exactly), so no time or value is rounded, at any magnitude."""


def results_csv(frame: pd.DataFrame, header: bool = True) -> str:
    """``frame`` as CSV text, the same text as ``frame.to_csv(index=False)``.

    For a table of floats alone (a run's results) each number is written as Python's ``repr``
    (NaN as an empty field), which is what pandas writes, joined here without pandas' per-cell
    formatting machinery (docs/benchmarks.md). Other tables go to pandas.
    """
    if not all(dtype == np.float64 for dtype in frame.dtypes):
        return frame.to_csv(index=False, header=header, float_format=FLOAT_FORMAT)
    head = frame.iloc[:0].to_csv(index=False) if header else ""  # (pandas quotes the names that need it)
    rows = frame.to_numpy().tolist()
    return head + "".join(",".join([repr(v) if v == v else "" for v in row]) + "\n" for row in rows)


def strict_json(value: Any) -> Any:
    """``value`` with every NaN or infinity (also inside dicts and lists) replaced by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    return value


def write_json(path: Path, data: Any) -> None:
    """Strict JSON (no NaN), written atomically."""
    write_text_atomically(path, json.dumps(strict_json(data), indent=2, allow_nan=False) + "\n")


class ResultsFolder:
    """An output folder held by one run (a context manager).

    Parameters
    ----------
    folder : Path
        The folder (made if missing).
    results_name : str
        The results table's file name in it.

    Raises
    ------
    ScenarioError
        Another run holds the folder.

    """

    def __init__(self, folder: Path, results_name: str) -> None:
        self.folder = folder
        self.results = folder / results_name
        self.partial = folder / f"{results_name}.partial"
        self._lock: IO[str] | None = None
        self._stream: IO[str] | None = None

    def __enter__(self) -> ResultsFolder:
        self.folder.mkdir(parents=True, exist_ok=True)
        lock = open(self.folder / LOCK_FILE, "w")  # noqa: SIM115 - held until __exit__
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            raise ScenarioError(
                f"{self.folder}: another run is writing into this folder; give this one another --out"
            ) from None
        self._lock = lock
        return self

    def stream(self, block: pd.DataFrame) -> None:
        """Append rows to the partial results file (the first block writes the header)."""
        if self._stream is None:
            self._stream = open(self.partial, "w", encoding="utf-8")  # noqa: SIM115 - closed in finish()
            self._stream.write(results_csv(block))
        else:
            self._stream.write(results_csv(block, header=False))
        self._stream.flush()

    def finish(self, frame: pd.DataFrame | None = None) -> None:
        """Put the results in place: the streamed rows, or ``frame`` when nothing was streamed."""
        if self._stream is not None:
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            self._stream = None
            os.replace(self.partial, self.results)
        elif frame is not None:
            write_text_atomically(self.results, results_csv(frame))

    def __exit__(self, *exc: object) -> None:
        if self._stream is not None:  # an error before finish() (a full disk): keep the .partial file as it is
            self._stream.close()
            self._stream = None
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
