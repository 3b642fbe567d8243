"""Running a scenario in ecos (``ecospy``), another FMI co-simulation engine, for cross-checks.

ecos reads the unchanged scenario folder (its SSD, the parameter set ``default``) and steps in
Jacobi order. Its native library needs ``libtbb.so.12`` (Debian: ``apt-get install libtbb12``).
The results have the master's columns, one row after each step.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from tqdm import tqdm

from stewart_fmu.cosim.components import describe_component, recorded_connectors
from stewart_fmu.cosim.master import FailedRunError, Master
from stewart_fmu.cosim.run_options import Engine, RunOptions, Sink
from stewart_fmu.cosim.ssp import Scenario, ScenarioError


def _ecos() -> type:
    try:
        from ecospy import EcosSimulation
    except ImportError as error:
        raise ScenarioError(f"the ecos engine needs ecospy and libtbb.so.12 ({error})") from None
    except OSError as error:  # the native library, without libtbb
        raise ScenarioError(f"ecos cannot load its library ({error}); apt-get install libtbb12") from None
    return EcosSimulation


def _read(simulation: object, reader: tuple[str, str, bool]) -> float:
    identifier, kind, _ = reader
    return float(simulation.get_real(identifier) if kind == "Real" else simulation.get_integer(identifier))


def run_ecos(scenario: Scenario, stop_time: float | None = None, progress: bool = True) -> pd.DataFrame:
    """Run ``scenario`` in ecos; the results as :class:`Master` writes them (without the row at the start).

    Raises
    ------
    ScenarioError
        ecospy or its library is missing, ecos cannot load the scenario, or a step fails.

    """
    simulation_class = _ecos()
    steps = scenario.steps_until(stop_time)
    scenario.require_fmus()
    Master(scenario, "jacobi", progress=False).check_initialization()  # as for libcosim
    readers, columns = [], ["time"]
    for spec in scenario.components:
        variables = describe_component(scenario, spec)
        kinds = {c.name: c.kind for c in spec.connectors}
        for name in recorded_connectors(spec, variables):
            readers.append((f"{spec.name}::{name}", variables[name].type, kinds[name] == "input"))
            columns.append(f"{spec.name}.{name}")
    try:
        simulation = simulation_class(scenario.step_size, ssp_path=str(scenario.folder.resolve()))
    except Exception as error:  # noqa: BLE001 - ecospy raises a bare Exception with ecos's message
        raise ScenarioError(f"scenario {scenario.name}: ecos cannot load it: {error}") from None
    table = np.empty((steps, len(columns)))
    try:
        simulation.init(scenario.start_time, "default")
        with tqdm(total=steps, desc=f"{scenario.name} (ecos)", unit="step", disable=not progress, leave=False) as bar:
            for k in range(steps):
                # An input is recorded as it was during the step (ecos has already passed the
                # next step's values in after it), an output as it is after the step.
                before = [_read(simulation, r) for r in readers if r[2]]
                try:
                    simulation.step(1)
                except Exception as error:  # noqa: BLE001 - as above
                    time = scenario.start_time + k * scenario.step_size
                    frame = pd.DataFrame(table[:k], columns=columns)
                    raise FailedRunError(
                        f"scenario {scenario.name}: ecos step at t = {time:.4g} s failed: {error}", "ecos", time, frame
                    ) from None
                inputs = iter(before)
                row = [scenario.start_time + (k + 1) * scenario.step_size]
                row += [next(inputs) if r[2] else _read(simulation, r) for r in readers]
                table[k] = row
                bar.update()
    finally:
        simulation.terminate()
        simulation.free()
    return pd.DataFrame(table, columns=columns)


def _run(scenario: Scenario, order: str, options: RunOptions, sink: Sink | None) -> pd.DataFrame:
    return run_ecos(scenario, options.stop_time, options.progress)


ENGINE = Engine("ecos", "ecos (ecospy), needs libtbb.so.12", ("jacobi",), swaps_fmus=False, run=_run)
"""ecos reads the SSD itself, so it runs the FMUs the SSD names."""
