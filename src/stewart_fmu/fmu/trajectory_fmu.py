"""PythonFMU adapter of the reference trajectories (:mod:`stewart_fmu.trajectories`).

Outputs at a communication point are the reference pose and its rate there. No module-level
state: one Python interpreter serves every FMU instance in a process.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import DefaultExperiment, Fmi2Slave

from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.fmu.guard import run_guarded
from stewart_fmu.fmu.state import capture, restore
from stewart_fmu.fmu.variables import Variable, group, register_variables
from stewart_fmu.model.platform import POSE_UNITS, RATE_UNITS
from stewart_fmu.trajectories import REFERENCE_POSE_NAMES, REFERENCE_RATE_NAMES, get_trajectory

_NAME = "trajectory"
_SCALE = "amplitude_scale"


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "output", POSE_UNITS, "Reference pose coordinate {name} in the base frame"),
        *group(REFERENCE_RATE_NAMES, "output", RATE_UNITS, "Time derivative {name} of the reference pose"),
        Variable(
            _NAME, "parameter", "circle", "", "Trajectory of SPEC.md section 4: circle, circle_osc, eight, eight_osc"
        ),
        Variable(_SCALE, "parameter", 1.0, "", "Factor on every amplitude of the trajectory (1: the paper's)"),
    ]


class Trajectory(Fmi2Slave):
    """Reference trajectory generator: the paper's Table 2 in metres about home."""

    author = "stewart-fmu"
    description = "Reference pose and rate of the Stewart platform (the paper's four trajectories)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    VARIABLES: tuple[Variable, ...] = tuple(_variables())

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {}
        register_variables(self, self.VARIABLES, self.values, self._initial_outputs)
        self.trajectory: Any = None
        self._start_time = 0.0
        self._initializing = False

    def _publish(self, time: float) -> None:
        pose, rate, _ = self.trajectory.evaluate(time)
        self.values.update(zip(REFERENCE_POSE_NAMES, (float(v) for v in pose[0]), strict=True))
        self.values.update(zip(REFERENCE_RATE_NAMES, (float(v) for v in rate[0]), strict=True))

    def _select(self) -> None:
        scale = float(check_finite(_SCALE, self.values[_SCALE])[0])
        if not 0.0 <= scale <= 2.0:
            raise ParameterError(f"{_SCALE} = {scale:g} is out of range; allowed range [0, 2]")
        self.trajectory = get_trajectory(str(self.values[_NAME])).scaled(scale)
        self._publish(self._start_time)

    def _initial_outputs(self) -> None:
        """In initialization mode, outputs are the reference at the start for the parameters set so far.

        Hosts such as fmpy's container FMU read them there, before fmi2ExitInitializationMode;
        a bad parameter is reported by fmi2ExitInitializationMode, not here.
        """
        if self._initializing:
            try:
                self._select()
            except Exception:  # noqa: BLE001, S110 - reported with fmi2Error by fmi2ExitInitializationMode
                pass

    def _initialize(self) -> None:
        self._initializing = False
        self._select()

    def enter_initialization_mode(self) -> None:
        """From here until fmi2ExitInitializationMode, outputs follow the parameters as they are set."""
        self._initializing = True

    def _step(self, current_time: float, step_size: float) -> None:
        if self.trajectory is None:
            raise ParameterError("the trajectory is not initialized (fmi2ExitInitializationMode failed)")
        self._publish(current_time + check_step_size(step_size))

    def setup_experiment(
        self, start_time: float, stop_time: float | None = None, tolerance: float | None = None
    ) -> None:
        """Remember the start time (s): the outputs after initialization are the reference there."""
        self._start_time = float(start_time)

    def _get_fmu_state(self) -> dict:
        """Every variable (the reference is a function of time: nothing else to keep)."""
        return capture(self, self.values, lambda: None)

    def _set_fmu_state(self, state: dict) -> None:
        restore(self, self.values, state, lambda core: None)

    def exit_initialization_mode(self) -> None:
        """Select the trajectory by name (an unknown name is fmi2Error, naming the allowed ones)."""
        run_guarded(self, "fmi2ExitInitializationMode", self._initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Publish the reference at the end of the step."""
        return run_guarded(self, "fmi2DoStep", lambda: self._step(current_time, step_size))
