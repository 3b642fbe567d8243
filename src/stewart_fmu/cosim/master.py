"""The master algorithm: a scenario's FMUs stepped together at a fixed step, on fmpy's FMU2Slave.

fmpy's own SSP runner ignores parameter bindings and the ``DefaultExperiment``; this master
applies both. Every FMU is instantiated with fmpy's ``FMU2Slave``, initialized with its
parameter values, and stepped from ``t_k = t_0 + k h`` to ``t_{k+1}`` (time is an integer step
count times the step, never an accumulated sum). Results are stamped at the end of each step;
the row at ``t_0`` holds the outputs after initialization.

Step orders
-----------
``gauss-seidel`` (default)
    Components step one after the other in the scenario's order (trajectory, controller,
    plant), each first reading the newest outputs of the others. The controller sees the
    plant's state at ``t_k`` and the reference at ``t_{k+1}``, and its forces act on the plant
    over the same step: no delay in the loop.
``jacobi``
    All components read the outputs at ``t_k``, then all step (what libcosim does). The forces
    that act over ``[t_k, t_{k+1}]`` were computed from the state at ``t_{k-1}``: one step of
    delay in the loop.
"""

from __future__ import annotations

import shutil
import signal
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2OK, fmi2Warning
from tqdm import tqdm

from stewart_fmu.cosim.components import describe_component, recorded_connectors
from stewart_fmu.cosim.fmi3_slave import fmi2_type
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.real_values import RealValues
from stewart_fmu.cosim.run_options import Engine, RunOptions, Sink
from stewart_fmu.cosim.ssp import ComponentSpec, Scenario, ScenarioError
from stewart_fmu.interrupts import HeldSignals

ALGORITHMS = ("gauss-seidel", "jacobi")
"""The master's step orders (the first is its default)."""


class ComponentCallError(ScenarioError):
    """An FMU call that failed: the message names the component, the call and the time."""

    def __init__(self, message: str, component: str, time: float) -> None:
        super().__init__(message)
        self.component = component
        self.time = time


class StoppedRunError(ScenarioError):
    """A run that ended before its stop time, with the rows it made (``frame``) and why.

    Attributes
    ----------
    frame : pandas.DataFrame
        The rows up to the last completed step (empty when none).
    time : float
        Simulation time (s) at which it stopped.
    exit_status : int
        The command line's exit status for it.

    """

    exit_status = 1

    def __init__(self, message: str, time: float, frame: pd.DataFrame) -> None:
        super().__init__(message)
        self.time = time
        self.frame = frame

    def failure(self) -> dict[str, object]:
        """What ``metrics.json`` records of it."""
        return {"time_s": self.time, "message": str(self)}


class FailedRunError(StoppedRunError):
    """A component's FMU call failed mid-run (or in initialization)."""

    def __init__(self, message: str, component: str, time: float, frame: pd.DataFrame) -> None:
        super().__init__(message, time, frame)
        self.component = component

    def failure(self) -> dict[str, object]:
        """The time, the component and the message."""
        return {"time_s": self.time, "component": self.component, "message": str(self)}


class InterruptedRunError(StoppedRunError):
    """SIGINT or SIGTERM stopped the run between two steps (exit status 128 + the signal)."""

    def __init__(self, signal_number: int, time: float, frame: pd.DataFrame) -> None:
        name = signal.Signals(signal_number).name
        super().__init__(f"scenario interrupted by {name} at t = {time:.4g} s", time, frame)
        self.exit_status = 128 + signal_number
        self.signal = name

    def failure(self) -> dict[str, object]:
        """The time, the signal and the message."""
        return {"time_s": self.time, "signal": self.signal, "message": str(self)}


class _Rows:
    """The results table as it grows, in blocks (no up-front allocation for the whole run)."""

    BLOCK = 500

    def __init__(self, columns: list[str], keep: bool, sink: Callable[[pd.DataFrame], None] | None) -> None:
        self.columns = columns
        self.keep = keep
        self.sink = sink
        self._blocks: list[np.ndarray] = []
        self._current: list[np.ndarray] = []

    def add(self, row: np.ndarray) -> None:
        self._current.append(row)
        if len(self._current) >= self.BLOCK:
            self._flush()

    def _flush(self) -> None:
        if not self._current:
            return
        block = np.vstack(self._current)
        self._current = []
        if self.sink is not None:
            self.sink(pd.DataFrame(block, columns=self.columns))
        self._blocks = [*self._blocks, block] if self.keep else [block[-1:]]

    def frame(self) -> pd.DataFrame:
        """Every row made so far (the last one only when not keeping), sent to the sink first."""
        self._flush()
        data = np.vstack(self._blocks) if self._blocks else np.empty((0, len(self.columns)))
        return pd.DataFrame(data, columns=self.columns)


@dataclass
class _Link:
    """Values of one type copied from one component's outputs to another's inputs, as two index lists."""

    source: int
    kind: str
    """The FMI 2.0 type: ``Real``, ``Integer`` or ``Boolean`` (FMI 3.0's Float64, Int32, Boolean)."""
    source_slots: list[int] | np.ndarray
    target_references: list[int]
    target_reals: RealValues | None = None
    """A Real link's target variables, once the target is instantiated (:meth:`bind`)."""

    def bind(self, target: _Running) -> None:
        """Make the buffers a Real link sets its target's variables through, and its slots an index array."""
        # (numpy turns a list index into an array at every use: 3 us a link and step, of 0.4)
        self.source_slots = np.asarray(self.source_slots, dtype=np.intp)
        if self.kind == "Real":
            self.target_reals = RealValues(target.host.slave, self.target_references)


CONNECTABLE = ("Real", "Integer", "Boolean")
"""The FMI 2.0 types a connection may carry (FMI 3.0's Float64, Int32 and Boolean read as them)."""


class _Running:
    """One component while the scenario runs: its host and the variables the master touches."""

    def __init__(self, spec: ComponentSpec, scenario: Scenario) -> None:
        self.spec = spec
        self.scenario = scenario
        variables = describe_component(scenario, spec)
        self.variables = variables
        self.recorded = recorded_connectors(spec, variables)
        kinds = [(slot, variables[name]) for slot, name in enumerate(self.recorded)]
        # Sorted once: read() runs every step, for every component.
        self._real_slots = np.array([slot for slot, v in kinds if _is_real(v)], dtype=int)
        self.real_recorded = [v.valueReference for _, v in kinds if _is_real(v)]
        booleans = [(slot, v.valueReference) for slot, v in kinds if v.type == "Boolean"]
        integers = [(slot, v.valueReference) for slot, v in kinds if not _is_real(v) and v.type != "Boolean"]
        self._boolean_slots, self._boolean_recorded = [s for s, _ in booleans], [r for _, r in booleans]
        self._integer_slots, self._integer_recorded = [s for s, _ in integers], [r for _, r in integers]
        self.host: FmuHost | None = None
        self._reals: RealValues | None = None

    def start(self) -> None:
        try:
            self.host = FmuHost(self.spec.source, self.spec.name)
        except FMICallException:
            raise
        except Exception as error:  # noqa: BLE001 - fmpy raises several types for an archive it cannot load
            detail = str(error).splitlines()[0] if str(error) else type(error).__name__
            where = f"scenario {self.scenario.name}: component {self.spec.name!r}"
            raise ScenarioError(f"{where}: cannot load {self.spec.source} ({detail})") from None
        self._reals = RealValues(self.host.slave, self.real_recorded)

    def read(self) -> np.ndarray:
        """The recorded variables' values now, in the order of :attr:`recorded` (one call per type)."""
        slave = self.host.slave
        values = np.empty(len(self.recorded))
        values[self._real_slots] = self._reals.get()
        if self._integer_recorded:
            values[self._integer_slots] = slave.getInteger(self._integer_recorded)
        if self._boolean_recorded:
            values[self._boolean_slots] = slave.getBoolean(self._boolean_recorded)
        return values

    def messages_since(self, start: int) -> list[str]:
        return [text for _, text in self.host.messages[start:]] if self.host else []


def _is_real(variable: Any) -> bool:
    """Whether an FMI 2.0 or 3.0 variable holds a Real (FMI 3.0: a Float64)."""
    return fmi2_type(variable.type) == "Real"


class Master:
    """Runs a :class:`Scenario` with a fixed step.

    Parameters
    ----------
    scenario : Scenario
        What to run (see :func:`stewart_fmu.cosim.ssp.load_scenario`).
    algorithm : str, optional
        ``"gauss-seidel"`` or ``"jacobi"``; by default the one the scenario names, else
        Gauss-Seidel.
    progress : bool
        Show a progress bar (on a terminal).
    warn : callable, optional
        Receives warnings that the FMUs log (printed to stderr by the command line).

    """

    def __init__(
        self,
        scenario: Scenario,
        algorithm: str | None = None,
        progress: bool = True,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        algorithm = scenario.step_order(algorithm)
        if algorithm not in ALGORITHMS:
            raise ScenarioError(f"algorithm = {algorithm!r} is unknown; allowed: {', '.join(ALGORITHMS)}")
        self.scenario = scenario
        self.algorithm = algorithm
        self.progress = progress
        self.warn = warn or (lambda message: None)

    def _links(self, running: list[_Running]) -> dict[int, list[_Link]]:
        """For each component, the values to copy into its inputs, grouped by source component and type."""
        index = {r.spec.name: i for i, r in enumerate(running)}
        links: dict[int, dict[tuple[int, str], _Link]] = {}
        for c in self.scenario.connections:
            for element in (c.start_element, c.end_element):
                if element not in index:
                    raise ScenarioError(f"scenario {self.scenario.name}: connection to unknown component {element!r}")
            source, target = index[c.start_element], index[c.end_element]
            source_variable = running[source].variables[c.start_connector]
            target_variable = running[target].variables[c.end_connector]
            kind, other = fmi2_type(source_variable.type), fmi2_type(target_variable.type)
            if kind != other or kind not in CONNECTABLE:
                raise ScenarioError(
                    f"scenario {self.scenario.name}: connection {c.start_element}.{c.start_connector} -> "
                    f"{c.end_element}.{c.end_connector} joins a {source_variable.type} to a {target_variable.type}; "
                    f"allowed: two variables of one type, {', '.join(CONNECTABLE)} (FMI 3.0: Float64, Int32, Boolean)"
                )
            link = links.setdefault(target, {}).setdefault((source, kind), _Link(source, kind, [], []))
            link.source_slots.append(running[source].recorded.index(c.start_connector))
            link.target_references.append(target_variable.valueReference)
        return {target: list(by_source.values()) for target, by_source in links.items()}

    def run(
        self,
        stop_time: float | None = None,
        keep: bool = True,
        after_step: Callable[[int], None] | None = None,
        sink: Callable[[pd.DataFrame], None] | None = None,
    ) -> pd.DataFrame:
        """Run from the start to ``stop_time`` (s; the scenario's by default).

        Parameters
        ----------
        stop_time : float, optional
            End of the run (s).
        keep : bool
            Keep every row (default); false keeps only the last one (for very long runs).
        after_step : callable, optional
            Called with the step number after each step (for example to sample memory).
        sink : callable, optional
            Receives the rows as they are made, in blocks (a table each; the first block holds
            the row after initialization), for example to stream them to disk.

        Returns
        -------
        pandas.DataFrame
            ``time`` and one column per recorded connector, ``<component>.<variable>``.

        Raises
        ------
        StoppedRunError
            A component's call failed (:class:`FailedRunError`) or SIGINT or SIGTERM arrived
            (:class:`InterruptedRunError`, checked between steps); it carries the rows made so far.
        ScenarioError
            A missing or invalid FMU, an unknown variable or a bad binding, found before any
            row was made; the message names the component, the call, the time and what the
            FMU logged.

        """
        s = self.scenario
        stop = s.stop_time if stop_time is None else float(stop_time)
        n_steps = s.steps_until(stop)
        s.require_fmus()
        h = s.step_size
        running = [_Running(spec, s) for spec in s.components]
        links = self._links(running)
        columns = ["time"] + [f"{r.spec.name}.{name}" for r in running for name in r.recorded]
        rows = _Rows(columns, keep, sink)
        time = s.start_time
        try:
            # So an interrupt never lands inside FMU code (where PythonFMU would destroy the instance
            # and the cleanup crash the process): the master stops between steps, keeping its rows.
            with HeldSignals() as signals:
                for component in running:
                    component.start()
                for target, target_links in links.items():
                    for link in target_links:
                        link.bind(running[target])
                for component in running:
                    self._call(component, "initialization", s.start_time, lambda c=component: self._initialize(c, stop))
                # The initial values, exchanged in order in initialization mode (FMI 2.0 lets a master
                # read outputs and set inputs there), so that each FMU leaves it with the initial
                # outputs of its sources: the NMPC prepares its first step from them.
                self._exchange_in_order(running, links)
                for component in running:
                    self._call(
                        component,
                        "initialization",
                        s.start_time,
                        lambda c=component: c.host.slave.exitInitializationMode(),
                    )
                outputs = self._exchange_in_order(running, links)  # what leaving initialization changed
                rows.add(np.concatenate([[s.start_time], *outputs]))
                bar = tqdm(total=n_steps, desc=s.name, unit="step", disable=not self.progress, leave=False)
                with bar:
                    for k in range(n_steps):
                        time = s.start_time + k * h
                        if signals.received:  # between steps: the rows up to ``time`` are complete
                            raise InterruptedRunError(signals.received, time, rows.frame())
                        self._step_all(running, links, outputs, time, h)
                        rows.add(np.concatenate([[s.start_time + (k + 1) * h], *outputs]))
                        bar.update()
                        if after_step is not None:
                            after_step(k + 1)
        except ComponentCallError as error:
            raise FailedRunError(str(error), error.component, error.time, rows.frame()) from None
        finally:
            for component in running:
                if component.host is not None:
                    unzip = component.host.unzip_dir
                    component.host.close()
                    shutil.rmtree(unzip, ignore_errors=True)
        return rows.frame()

    def check_initialization(self) -> None:
        """Initialize the scenario's FMUs and take one step, raising what the FMUs refuse as one line.

        For engines that abort the whole process (libcosim: an uncaught C++ exception) when an
        FMU fails to initialize: they run this first.
        """
        self.run(self.scenario.start_time + self.scenario.step_size, keep=False)

    def _step_all(
        self, running: list[_Running], links: dict[int, list[_Link]], outputs: list[np.ndarray], time: float, h: float
    ) -> None:
        """One communication step of every component, in the master's order; ``outputs`` updated."""
        if self.algorithm == "jacobi":
            snapshot = [values.copy() for values in outputs]
            for i in range(len(running)):
                self._set_inputs(i, running, links, snapshot)
        for i, component in enumerate(running):
            if self.algorithm == "gauss-seidel":
                self._set_inputs(i, running, links, outputs)
            self._call(component, "fmi2DoStep", time, lambda c=component, t=time: c.host.slave.doStep(t, h))
            # Read after its step: its inputs do not change again before the next one.
            outputs[i] = component.read()

    def _initialize(self, component: _Running, stop: float) -> None:
        component.host.enter_initialization(self.scenario.start_time, stop, **component.spec.parameters)

    def _exchange_in_order(self, running: list[_Running], links: dict[int, list[_Link]]) -> list[np.ndarray]:
        """Set every component's inputs from its sources' outputs, in order; the outputs after it."""
        outputs = [component.read() for component in running]
        for i, component in enumerate(running):
            self._set_inputs(i, running, links, outputs)
            outputs[i] = component.read()
        return outputs

    @staticmethod
    def _set_inputs(target: int, running: list[_Running], links: dict[int, list[_Link]], outputs: list) -> None:
        """Set component ``target``'s inputs from ``outputs`` (one array per component)."""
        slave = running[target].host.slave
        for link in links.get(target, []):
            values = outputs[link.source][link.source_slots]  # (recorded as floats: whole for the others)
            if link.kind == "Real":  # (through the buffers bound when the run started)
                link.target_reals.set(values)
            elif link.kind == "Integer":
                slave.setInteger(link.target_references, [int(v) for v in values])
            else:
                slave.setBoolean(link.target_references, [bool(v) for v in values])

    def _call(self, component: _Running, call: str, time: float, action: Callable[[], object]) -> None:
        seen = len(component.host.messages)
        try:
            result = action()
        except FMICallException as error:
            logged = "; ".join(component.messages_since(seen)) or str(error)
            raise ComponentCallError(
                f"scenario {self.scenario.name}: {component.spec.name} ({component.spec.source.name}) {call} "
                f"at t = {time:.4g} s failed: {logged}",
                component.spec.name,
                time,
            ) from None
        if isinstance(result, int) and result != fmi2OK:
            raise ComponentCallError(
                f"scenario {self.scenario.name}: {component.spec.name} {call} returned status {result}",
                component.spec.name,
                time,
            )
        for status, text in component.host.messages[seen:]:
            if status in (fmi2Warning, fmi2Discard):
                self.warn(f"{component.spec.name} at t = {time:.4g} s: {text}")


def _run(scenario: Scenario, order: str, options: RunOptions, sink: Sink | None) -> pd.DataFrame:
    return Master(scenario, order, options.progress, options.warn).run(options.stop_time, sink=sink)


ENGINE = Engine("master", "the project's master algorithm (fmpy)", ALGORITHMS, swaps_fmus=True, run=_run)
