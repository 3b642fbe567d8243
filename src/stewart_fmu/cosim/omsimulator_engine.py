"""Running a scenario in OMSimulator (OpenModelica's FMI and SSP engine), for cross-checks.

OMSimulator has no wheel: it is found as ``$STEWART_FMU_OMSIMULATOR`` or as ``OMSimulator`` on
the ``PATH`` (a build from source installs ``bin/OMSimulator``). The scenario goes to it as the
archive of ``stewart-fmu export-ssp`` (swapped FMUs included), which its fixed-step master runs
in Jacobi order; the results come back from its MAT file at full precision (its CSV has eight
digits). The rows are the master's columns, one row after each step.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from stewart_fmu.cosim.components import describe_component, recorded_connectors
from stewart_fmu.cosim.master import FailedRunError
from stewart_fmu.cosim.run_options import Engine, RunOptions, Sink
from stewart_fmu.cosim.ssp import Scenario, ScenarioError
from stewart_fmu.cosim.ssp_archive import write_archive

OMSIMULATOR_VARIABLE = "STEWART_FMU_OMSIMULATOR"
"""The environment variable naming the OMSimulator executable (else ``OMSimulator`` on the PATH)."""
RESULT_FILE = "omsimulator.mat"


def omsimulator_executable() -> Path | None:
    """The OMSimulator executable, or None where there is none."""
    named = os.environ.get(OMSIMULATOR_VARIABLE)
    if named:
        return Path(named) if Path(named).is_file() else None
    found = shutil.which("OMSimulator")
    return Path(found) if found else None


def read_result_file(path: Path) -> pd.DataFrame:
    """An OpenModelica MAT v4 result file (``binTrans``: names column-wise, variables as rows) as a table.

    Every row of ``data_2`` (the signals over time) and of ``data_1`` (the constants, repeated)
    becomes a column named as in the file, sign included (``dataInfo``'s negative index).
    """
    import scipy.io  # (only this engine needs SciPy)

    content = scipy.io.loadmat(str(path), chars_as_strings=False)
    names = ["".join(column).rstrip() for column in np.asarray(content["name"]).T]
    info = np.asarray(content["dataInfo"])
    signals = np.asarray(content["data_2"])
    columns = {}
    for k, name in enumerate(names):
        matrix = np.asarray(content[f"data_{int(info[0, k]) or 2}"])  # 0: the abscissa, time, in data_2
        row = np.sign(info[1, k]) * matrix[abs(int(info[1, k])) - 1]
        columns[name] = row if row.size == signals.shape[1] else np.full(signals.shape[1], row[0])
    return pd.DataFrame(columns)


def run_omsimulator(scenario: Scenario, stop_time: float | None = None) -> pd.DataFrame:
    """Run ``scenario`` in OMSimulator; the results as :class:`Master` writes them (without the row at the start).

    One OMSimulator process runs the whole scenario, with no progress to show on the way.

    Raises
    ------
    ScenarioError
        OMSimulator is not found, or it cannot load or run the scenario (its error lines).

    """
    executable = omsimulator_executable()
    if executable is None:
        raise ScenarioError(
            f"the omsimulator engine needs OMSimulator: set {OMSIMULATOR_VARIABLE} or put it on the PATH"
        )
    steps = scenario.steps_until(stop_time)
    scenario.require_fmus()
    end = scenario.start_time + steps * scenario.step_size
    with tempfile.TemporaryDirectory(prefix="stewart-fmu-omsimulator-") as work:
        archive = write_archive(scenario, Path(work) / f"{scenario.name}.ssp")
        command = [
            str(executable),
            str(archive),
            f"--startTime={scenario.start_time!r}",
            f"--stopTime={end!r}",
            f"--resultFile={RESULT_FILE}",
            f"--tempDir={work}",
        ]
        run = subprocess.run(command, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # OMSimulator drops String connectors and bindings on import (the trajectory is bound
        # by number too); those are the only errors a run of ours may show.
        errors = [
            line
            for line in run.stdout.splitlines()
            if line.startswith("error:") and "String" not in line and "Unknown ParameterBinding-type" not in line
        ]
        result = Path(work) / RESULT_FILE
        rows = _rows(scenario, read_result_file(result), steps) if result.is_file() else pd.DataFrame()
    if run.returncode != 0 or errors or len(rows) < steps:
        detail = "; ".join(errors) or f"exit status {run.returncode}"
        time = float(rows["time"].iloc[-1]) if len(rows) else scenario.start_time
        raise FailedRunError(f"scenario {scenario.name}: OMSimulator failed: {detail}", "omsimulator", time, rows)
    return rows


def _rows(scenario: Scenario, table: pd.DataFrame, steps: int) -> pd.DataFrame:
    """The master's columns and rows (after each step) from OMSimulator's result table."""
    system = f"{scenario.name}.{scenario.name}."
    table.columns = [c.removeprefix(system) for c in table.columns]
    # Two rows a communication point: before and after the inputs are passed on. The first is
    # the master's row: the inputs as they were during the step that ended there.
    first = table.groupby("time", sort=True).first()
    columns = ["time"]
    for spec in scenario.components:
        variables = describe_component(scenario, spec)
        columns += [f"{spec.name}.{name}" for name in recorded_connectors(spec, variables)]
    missing = [c for c in columns[1:] if c not in first.columns]
    if missing:
        raise ScenarioError(f"scenario {scenario.name}: OMSimulator's results lack {', '.join(missing)}")
    return first.reset_index()[columns].iloc[1 : steps + 1].reset_index(drop=True).astype(float)


def _run(scenario: Scenario, order: str, options: RunOptions, sink: Sink | None) -> pd.DataFrame:
    return run_omsimulator(scenario, options.stop_time)


ENGINE = Engine("omsimulator", "OpenModelica's OMSimulator (built from source)", ("jacobi",), swaps_fmus=True, run=_run)
"""OMSimulator gets the archive of the scenario as loaded, swapped FMUs included."""
