"""What a run is asked for, and what an engine can do: two small records from the command line to the engines."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from stewart_fmu.cosim.ssp import Scenario, ScenarioError

Sink = Callable[[pd.DataFrame], None]
"""Receives a run's rows as they are made, in blocks (to stream them to disk)."""


@dataclass(frozen=True)
class RunOptions:
    """One run's options.

    Attributes
    ----------
    stop_time : float or None
        End of the run (s); the scenario's when None.
    algorithm : str or None
        Step order, ``"gauss-seidel"`` or ``"jacobi"``; when None, the engine's only one, else
        the scenario's, else Gauss-Seidel.
    progress : bool
        Show a progress bar (on a terminal).
    warn : callable or None
        Receives each warning (the step order against a controller's setting, what the FMUs
        log as warnings); None prints them to stderr.
    engine : str
        The co-simulation engine, a name of :data:`stewart_fmu.cosim.engines.ENGINES`.
    fmus : mapping
        Component name -> another FMU file for it (the SSD unchanged).
    settings : mapping
        ``component.variable`` -> value text, bound over the SSD's bindings (``--set``).
    native : bool
        Run every component that has a native twin on the twin (``--native``).

    """

    stop_time: float | None = None
    algorithm: str | None = None
    progress: bool = True
    warn: Callable[[str], None] | None = None
    engine: str = "master"
    fmus: Mapping[str, Path] = field(default_factory=dict)
    settings: Mapping[str, str] = field(default_factory=dict)
    native: bool = False


EngineRun = Callable[[Scenario, str, RunOptions, Sink | None], pd.DataFrame]
"""``(scenario, step order, options, sink) -> results``, raising StoppedRunError with the rows it made."""


@dataclass(frozen=True)
class Engine:
    """A co-simulation engine and its rules (each engine's module declares its own).

    Attributes
    ----------
    name : str
        What ``--engine`` calls it.
    description : str
        One line for the help.
    step_orders : tuple of str
        The step orders it can run (others than the project's master: Jacobi only).
    swaps_fmus : bool
        Whether it runs other FMU files for components (``--fmu``); an engine that reads the
        SSD itself runs the FMUs it names.
    run : callable
        Runs a scenario (:data:`EngineRun`).

    """

    name: str
    description: str
    step_orders: tuple[str, ...]
    swaps_fmus: bool
    run: EngineRun

    def step_order(self, scenario: Scenario, requested: str | None) -> str:
        """The order a run of ``scenario`` steps in: its only one, or the requested, the scenario's, Gauss-Seidel."""
        if len(self.step_orders) == 1:
            only = self.step_orders[0]
            if requested not in (None, only):
                raise ScenarioError(f"--algorithm {requested}: {self.name} steps in {only} order only")
            return only
        order = scenario.step_order(requested)
        if order not in self.step_orders:
            raise ScenarioError(f"algorithm = {order!r} is unknown; allowed: {', '.join(self.step_orders)}")
        return order

    def check(self, options: RunOptions) -> None:
        """Refuse what this engine cannot do with one line."""
        if options.fmus and not self.swaps_fmus:
            raise ScenarioError(f"--fmu: {self.name} reads the FMUs the SSD names; swap them with the master engine")
        if options.native and not self.swaps_fmus:
            raise ScenarioError(
                f"--native: {self.name} reads the FMUs the SSD names; export the scenario with "
                "`stewart-fmu export-ssp SCENARIO --native` and run the archive"
            )
