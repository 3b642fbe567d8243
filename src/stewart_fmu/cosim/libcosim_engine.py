"""Running a scenario in libcosim (the Open Simulation Platform's engine, through libcosimpy).

libcosim reads the same ``SystemStructure.ssd`` (plain SSP 1.0, its parameter bindings and the
``osp:FixedStepAlgorithm`` step) and steps all FMUs at once, reading the outputs of the step
before: the project's master in Jacobi order does the same, so the two must agree.
The results have the project master's columns; libcosim initializes inside its first step,
so the table starts at the first communication point after the start.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pandas as pd
from tqdm import tqdm

from stewart_fmu.cosim.master import FailedRunError, Master
from stewart_fmu.cosim.run_options import Engine, RunOptions, Sink
from stewart_fmu.cosim.ssp import Scenario, ScenarioError

_NANOSECONDS = 1_000_000_000


def _libcosim_error() -> str:
    from libcosimpy._internal import libcosimc

    message = libcosimc().cosim_last_error_message
    message.restype = ctypes.c_char_p
    return (message() or b"").decode("utf-8", "replace")


def run_libcosim(scenario: Scenario, stop_time: float | None = None, progress: bool = True) -> pd.DataFrame:
    """Run ``scenario`` (see :func:`load_scenario`) with libcosim; the results as :class:`Master` writes them.

    Raises
    ------
    ScenarioError
        libcosimpy is missing, libcosim cannot load the scenario, or a step fails.

    """
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        raise ScenarioError("the libcosim engine needs libcosimpy (pip install libcosimpy==0.0.6)") from None

    steps = scenario.steps_until(stop_time)
    scenario.require_fmus()
    Master(scenario, "jacobi", progress=False).check_initialization()  # libcosim would abort the process
    log_output_level(CosimLogLevel.ERROR)
    step_ns = round(scenario.step_size * _NANOSECONDS)
    try:
        execution = CosimExecution.from_ssp_file(str(scenario.folder.resolve()), step_size=step_ns)
    except AssertionError:
        raise ScenarioError(f"scenario {scenario.name}: libcosim cannot load it: {_libcosim_error()}") from None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}

    columns, readers, ordered = ["time"], [], ["time"]
    for component in scenario.components:
        index = slaves[component.name]
        variables = {v.name.decode(): v for v in execution.slave_variables(index)}
        names = [c.name for c in component.connectors if c.kind in ("input", "output")]
        reals = [n for n in names if variables[n].type == CosimVariableType.REAL.value]
        integers = [n for n in names if variables[n].type == CosimVariableType.INTEGER.value]
        readers.append((index, [variables[n].reference for n in reals], [variables[n].reference for n in integers]))
        columns += [f"{component.name}.{n}" for n in reals + integers]
        ordered += [f"{component.name}.{n}" for n in names if n in reals or n in integers]
    table = np.empty((steps, len(columns)))
    with tqdm(total=steps, desc=f"{scenario.name} (libcosim)", unit="step", disable=not progress, leave=False) as bar:
        for k in range(steps):
            if not execution.step(1):
                time = scenario.start_time + k * scenario.step_size
                raise FailedRunError(
                    f"scenario {scenario.name}: libcosim step at t = {time:.4g} s failed: {_libcosim_error()}",
                    "libcosim",
                    time,
                    pd.DataFrame(table[:k], columns=columns)[ordered],
                )
            row = [scenario.start_time + (k + 1) * scenario.step_size]
            for index, real_refs, integer_refs in readers:
                row += list(observer.last_real_values(index, real_refs)) if real_refs else []
                row += list(observer.last_integer_values(index, integer_refs)) if integer_refs else []
            table[k] = row
            bar.update()
    return pd.DataFrame(table, columns=columns)[ordered]  # the master's column order


def _run(scenario: Scenario, order: str, options: RunOptions, sink: Sink | None) -> pd.DataFrame:
    return run_libcosim(scenario, options.stop_time, options.progress)


ENGINE = Engine("libcosim", "the Open Simulation Platform's engine", ("jacobi",), swaps_fmus=False, run=_run)
"""libcosim reads the SSD itself, so it runs the FMUs the SSD names."""
