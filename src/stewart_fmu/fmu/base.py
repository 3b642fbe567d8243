"""The base class of the project's PythonFMU adapters: what every adapter does the same way.

An adapter supplies its variable table, how to make its core from the parameters, how to
step it and how to apply parameter changes; this class holds the values, registers the
variables, guards the FMI calls (an error is fmi2Error and the instance stays usable),
saves and restores the FMU state and releases the core in ``fmi2Terminate``.

PythonFMU's builder exports the non-abstract class of the adapter's module with the longest
inheritance chain; this class is abstract, so the adapter is always the one exported. No
module-level state: one Python interpreter serves every FMU instance in a process.
"""

from __future__ import annotations

import math
import os
import sys
from abc import abstractmethod
from pathlib import Path
from typing import Any, ClassVar

from pythonfmu import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from stewart_fmu.errors import ParameterError, check_step_size
from stewart_fmu.fmu.access import CheckedAccess
from stewart_fmu.fmu.guard import run_guarded
from stewart_fmu.fmu.lifecycle import Lifecycle, Phase
from stewart_fmu.fmu.logged_messages import LoggedMessages, interned_category, private_text
from stewart_fmu.fmu.state import capture, restore
from stewart_fmu.fmu.variables import Variable, register_variables


def _move_to_end_of_sys_path(resources: str | None) -> None:
    """Move this FMU's resources folder, which PythonFMU put first on ``sys.path``, to its end.

    The host's interpreter keeps ``sys.path``: first there, the folder (with its partial copy
    of ``stewart_fmu``) would shadow an installed package in every process the host spawns (a
    Dask worker then failed to import the sweep's code). Last, it still serves a host that has
    no other copy (a C host), and PythonFMU's builder can still remove it.
    """
    if resources:
        folder = os.path.realpath(resources)
        ours = [entry for entry in sys.path if entry and os.path.realpath(entry) == folder]
        if ours:  # once: PythonFMU inserts it again for every instance
            sys.path[:] = [entry for entry in sys.path if entry not in ours] + ours[:1]


def shipped_library(fmu: str, what: str, file_name: str, built: tuple[Path | None, str]) -> dict[str, Path]:
    """``{file_name: library}`` for a compile result ``(library, why not)``; without a library, a warning and none."""
    library, message = built
    if library is None:
        print(f"warning: {fmu}: {what} not compiled ({message}); it will run uncompiled", file=sys.stderr)
        return {}
    return {file_name: library}


class CoreSlave(CheckedAccess):
    """An FMU whose behaviour is one core object, made in fmi2ExitInitializationMode.

    Attributes
    ----------
    VARIABLES : tuple of Variable
        The adapter's FMU variables, each declared once.
    CORE_NAME : str
        What the core is called in messages ("plant", "PID", ...).
    OUTPUTS_IN_INITIALIZATION : bool
        Whether the outputs follow the parameters while in initialization mode (the core is
        made from the parameters set so far when an output is read there), for hosts such as
        fmpy's container FMU that read them before fmi2ExitInitializationMode.
    core : object or None
        The core; None before initialization, after a failed one and after fmi2Terminate.

    """

    author = "stewart-fmu"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    VARIABLES: ClassVar[tuple[Variable, ...]] = ()
    CORE_NAME: ClassVar[str] = "core"
    OUTPUTS_IN_INITIALIZATION: ClassVar[bool] = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._logged = LoggedMessages(self.log_queue)
        _move_to_end_of_sys_path(self.resources)
        self.values: dict[str, Any] = {}
        hook = self._outputs_in_initialization if self.OUTPUTS_IN_INITIALIZATION else None
        register_variables(self, self.VARIABLES, self.values, hook)
        self.core: Any = None
        self.start_time = 0.0
        self._initial_key: tuple[Any, ...] | None = None

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug: Any = None) -> None:
        """Log ``msg`` to the host as PythonFMU does, without the memory its library keeps of each message."""
        self._logged.release()
        category = sys.intern(category) if category else interned_category(status.name, self.log_categories)
        super().log(private_text(msg), status, category, debug)
        self._logged.handed(self.log_queue[-1])

    def __del__(self) -> None:
        # The library reads the last call's messages before it lets the instance go: release them.
        logged = getattr(self, "_logged", None)
        if logged is not None:
            logged.release()

    # -- what an adapter supplies --------------------------------------------------------
    @abstractmethod
    def _make_core(self) -> Any:
        """The core for the current parameter (and input) values; raises a StewartError if invalid."""

    @abstractmethod
    def _step_core(self, core: Any, current_time: float, step_size: float) -> None:
        """Advance ``core`` by one communication step (s) and write its outputs into :attr:`values`."""

    def _apply_parameter_changes(self, core: Any) -> None:
        """Apply tunable parameters changed since the last step (validated; none by default)."""

    def _publish_initial(self, core: Any) -> None:
        """Write the outputs of a newly made ``core`` into :attr:`values` (none by default)."""

    def _snapshot_core(self, core: Any) -> dict | None:
        """The core's internal state as plain data (its ``snapshot()`` by default)."""
        return core.snapshot()

    def _restore_core(self, core: Any, snapshot: dict) -> None:
        """Put the core back to a :meth:`_snapshot_core` (its ``restore()`` by default)."""
        core.restore(snapshot)

    def _release(self) -> None:
        """Drop what the adapter keeps beside the core (CasADi objects) in fmi2Terminate."""

    @classmethod
    def compiled_libraries(cls, cache: Path) -> dict[str, Path]:
        """Libraries to ship in ``resources/`` (file name -> built file), compiled at build time into ``cache``.

        None by default. An adapter whose core runs generated C compiles it here; where that
        fails it prints a warning and returns none, and the FMU runs the uncompiled functions.
        """
        return {}

    # -- the FMI calls ---------------------------------------------------------------------
    def _start_core(self) -> None:
        self.core = self._make_core()
        self._publish_initial(self.core)

    @property
    def _initializing(self) -> bool:
        return self.lifecycle.phase is Phase.INITIALIZATION

    def _outputs_in_initialization(self) -> None:
        """In initialization mode, make the core from the parameters set so far (once per set of values).

        A bad parameter is reported by fmi2ExitInitializationMode, not here.
        """
        if not self._initializing:
            return
        key = tuple(self.values[v.name] for v in self.VARIABLES if v.causality == "parameter")
        if key == self._initial_key:
            return
        try:
            self._start_core()
            self._initial_key = key
        except Exception:  # noqa: BLE001, S110 - reported with fmi2Error by fmi2ExitInitializationMode
            pass

    def _initialize(self) -> None:
        self.lifecycle.check("fmi2ExitInitializationMode")
        self.core = None
        self._start_core()  # a bad parameter raises here: still in initialization mode, to be set again
        self.lifecycle.phase = Phase.STEPPING

    def _step(self, current_time: float, step_size: float) -> None:
        self.lifecycle.check_step(current_time, step_size)
        check_step_size(step_size)
        core = self.core
        self._apply_parameter_changes(core)
        self._step_core(core, current_time, step_size)
        self.lifecycle.time = current_time + step_size

    def _restore(self, saved: dict) -> None:
        """Put back the lifecycle and the core of :meth:`_core_snapshot` (the variables are back already)."""
        lifecycle = Lifecycle.from_snapshot(saved.get("lifecycle"))
        snapshot = saved.get("core")
        if lifecycle.phase is Phase.STEPPING:
            if self.core is None:  # saved while stepping, restored into an instance before or after it
                self.core = self._make_core()
            try:
                self._apply_parameter_changes(self.core)
            except ParameterError:
                pass  # a bad value set before the state was saved: the next step reports it, as it would have
            if snapshot is not None:
                self._restore_core(self.core, snapshot)
        else:
            self.core, self._initial_key = None, None
            self._release()
        self.lifecycle = lifecycle

    def setup_experiment(
        self, start_time: float, stop_time: float | None = None, tolerance: float | None = None
    ) -> None:
        """Remember the start time (s), where the first step must start, and the stop time."""
        run_guarded(self, "fmi2SetupExperiment", lambda: self._setup(start_time, stop_time))

    def _setup(self, start_time: float, stop_time: float | None) -> None:
        self.lifecycle.check("fmi2SetupExperiment")
        start = float(start_time)
        stop = None if stop_time is None else float(stop_time)
        if not math.isfinite(start) or (stop is not None and not (stop >= start and not math.isnan(stop))):
            raise ParameterError(
                f"startTime = {start_time!r} s, stopTime = {stop_time!r} s; allowed: finite, stop >= start"
            )
        self.start_time = self.lifecycle.time = start
        self.lifecycle.stop_time = stop

    def enter_initialization_mode(self) -> None:
        """From here until fmi2ExitInitializationMode, outputs may follow the parameters as they are set."""

        def enter() -> None:
            self.lifecycle.check("fmi2EnterInitializationMode")
            self.lifecycle.phase = Phase.INITIALIZATION

        run_guarded(self, "fmi2EnterInitializationMode", enter)

    def exit_initialization_mode(self) -> None:
        """Check the parameters and make the core (an invalid value is fmi2Error with its message)."""
        run_guarded(self, "fmi2ExitInitializationMode", self._initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step from ``current_time`` (s) of ``step_size`` (s)."""
        return run_guarded(self, "fmi2DoStep", lambda: self._step(current_time, step_size))

    def _core_snapshot(self) -> dict:
        core = (
            None if self.core is None or self.lifecycle.phase is not Phase.STEPPING else self._snapshot_core(self.core)
        )
        return {"lifecycle": self.lifecycle.snapshot(), "core": core}

    def _get_fmu_state(self) -> dict:
        """Every variable, the lifecycle and the core's internal state."""
        return capture(self, self.values, self._core_snapshot)

    def _set_fmu_state(self, state: dict) -> None:
        restore(self, self.VARIABLES, self.values, state, self._core_snapshot, self._restore)

    def terminate(self) -> None:
        """Release the core and its CasADi objects (hosts that are not Python can crash at exit otherwise)."""

        def end() -> None:
            self.lifecycle.check("fmi2Terminate")
            self.lifecycle.phase = Phase.TERMINATED
            self.core = None
            self._release()

        run_guarded(self, "fmi2Terminate", end)
