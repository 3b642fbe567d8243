"""PythonFMU adapter of the joint-space PID (:mod:`stewart_fmu.control.pid`).

Its parameters are the gains and the platform geometry that its inverse kinematics uses. No
module-level state: one Python interpreter serves every FMU instance in a process.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import DefaultExperiment, Fmi2Slave

from stewart_fmu.control.pid import Pid, PidSettings
from stewart_fmu.errors import ParameterError
from stewart_fmu.fmu.guard import run_guarded
from stewart_fmu.fmu.state import capture, restore
from stewart_fmu.fmu.variables import (
    DeclaredGroup,
    Variable,
    declared_variables,
    group,
    platform_parameter_variables,
    register_variables,
)
from stewart_fmu.model.parameters import GEOMETRY_NAMES, PlatformParameters
from stewart_fmu.model.platform import FORCE_NAMES, LEG_NAMES, LEG_RATE_NAMES, POSE_UNITS, StewartPlatformModel
from stewart_fmu.trajectories import REFERENCE_POSE_NAMES


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "input", POSE_UNITS, "Reference pose coordinate {name}"),
        *group(LEG_NAMES, "input", "m", "Measured length of leg {index}"),
        *group(LEG_RATE_NAMES, "input", "m/s", "Measured rate of extension of leg {index}"),
        *group(FORCE_NAMES, "output", "N", "Force command for actuator {index}"),
        *declared_variables(PidSettings),
        *platform_parameter_variables(GEOMETRY_NAMES),
    ]


class PID(Fmi2Slave):
    """PID in joint space: reference pose -> inverse kinematics -> one PID loop per leg."""

    author = "stewart-fmu"
    description = "Joint-space PID of the Stewart platform (the paper's gains kp=200, ki=800, kd=10)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    VARIABLES: tuple[Variable, ...] = tuple(_variables())

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {}
        register_variables(self, self.VARIABLES, self.values)
        self.gains = DeclaredGroup(PidSettings, self.values)
        self.geometry = DeclaredGroup(PlatformParameters, self.values)
        self.pid: Pid | None = None

    def _initialize(self) -> None:
        self.pid = Pid(self.gains.read(), StewartPlatformModel(self.geometry.read()))

    def _apply_parameter_changes(self, pid: Pid) -> None:
        """Tunable gains and geometry: validated and applied only when they changed."""
        if self.gains.changed():
            pid.settings = self.gains.read()
        if self.geometry.changed():
            pid.model.set_parameters(self.geometry.read())

    def _step(self, step_size: float) -> None:
        pid = self.pid
        if pid is None:
            raise ParameterError("the PID is not initialized (fmi2ExitInitializationMode failed)")
        self._apply_parameter_changes(pid)
        values = self.values
        force = pid.step(
            [values[name] for name in REFERENCE_POSE_NAMES],
            [values[name] for name in LEG_NAMES],
            [values[name] for name in LEG_RATE_NAMES],
            step_size,
        )
        values.update(zip(FORCE_NAMES, (float(f) for f in force), strict=True))

    def _get_fmu_state(self) -> dict:
        """Every variable, the integrators and the previous reference lengths."""
        return capture(self, self.values, lambda: None if self.pid is None else self.pid.snapshot())

    def _set_fmu_state(self, state: dict) -> None:
        restore(self, self.values, state, self._restore_core)

    def _restore_core(self, core: dict | None) -> None:
        if core is None:
            return
        if self.pid is None:
            raise ParameterError("fmi2SetFMUstate: restore a running PID's state into an initialized instance")
        self._apply_parameter_changes(self.pid)
        self.pid.restore(core)

    def exit_initialization_mode(self) -> None:
        """Check the gains and the geometry; zero the integrators."""
        run_guarded(self, "fmi2ExitInitializationMode", self._initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Compute the forces for the next step from the inputs set now."""
        return run_guarded(self, "fmi2DoStep", lambda: self._step(step_size))

    def terminate(self) -> None:
        """Release the CasADi objects."""
        self.pid = None
