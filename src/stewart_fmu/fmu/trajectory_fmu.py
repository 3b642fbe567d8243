"""PythonFMU adapter of the reference trajectories (:mod:`stewart_fmu.trajectories`).

Outputs at a communication point are the reference pose and its rate there.
"""

from __future__ import annotations

from typing import Any

from stewart_fmu.errors import ParameterError, check_finite, check_step_size
from stewart_fmu.fmu.base import CoreSlave
from stewart_fmu.fmu.variables import Variable, group
from stewart_fmu.names import POSE_UNITS, RATE_UNITS, REFERENCE_POSE_NAMES, REFERENCE_RATE_NAMES
from stewart_fmu.trajectories import TRAJECTORIES, get_trajectory
from stewart_fmu.trajectories import Trajectory as Reference

_NAME = "trajectory"
_NUMBER = "trajectory_number"
_SCALE = "amplitude_scale"


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "output", POSE_UNITS, "Reference pose coordinate {name} in the base frame"),
        *group(REFERENCE_RATE_NAMES, "output", RATE_UNITS, "Time derivative {name} of the reference pose"),
        Variable(
            _NAME,
            "parameter",
            "circle",
            "",
            "Trajectory (docs/contract.md section 4): circle, circle_osc, eight, eight_osc",
        ),
        Variable(
            _NUMBER,
            "parameter",
            0,
            "",
            "The trajectory by number, for hosts that set no String parameters: "
            + ", ".join(f"{i} {name}" for i, name in enumerate(TRAJECTORIES, start=1))
            + " (0: by the name in trajectory)",
        ),
        Variable(_SCALE, "parameter", 1.0, "", "Factor on every amplitude of the trajectory (1: the paper's)"),
    ]


class Trajectory(CoreSlave):
    """Reference trajectory generator: the paper's Table 2 in metres about home."""

    description = "Reference pose and rate of the Stewart platform (the paper's four trajectories)"
    VARIABLES = tuple(_variables())
    CORE_NAME = "trajectory"
    OUTPUTS_IN_INITIALIZATION = True

    def _publish(self, trajectory: Reference, time: float) -> None:
        pose, rate, _ = trajectory.evaluate(time)
        self.values.update(zip(REFERENCE_POSE_NAMES, (float(v) for v in pose[0]), strict=True))
        self.values.update(zip(REFERENCE_RATE_NAMES, (float(v) for v in rate[0]), strict=True))

    def _make_core(self) -> Reference:
        """The trajectory chosen by name, its amplitudes scaled (an unknown name lists the allowed ones)."""
        scale = float(check_finite(_SCALE, self.values[_SCALE])[0])
        if not 0.0 <= scale <= 2.0:
            raise ParameterError(f"{_SCALE} = {scale:g} is out of range; allowed range [0, 2]")
        number = self.values[_NUMBER]
        names = list(TRAJECTORIES)
        if not 0 <= number <= len(names):
            raise ParameterError(f"{_NUMBER} = {number} is out of range; allowed range [0, {len(names)}]")
        name = names[number - 1] if number else str(self.values[_NAME])
        return get_trajectory(name).scaled(scale)

    def _publish_initial(self, core: Reference) -> None:
        self._publish(core, self.start_time)

    def _step_core(self, core: Reference, current_time: float, step_size: float) -> None:
        """Publish the reference at the end of the step."""
        self._publish(core, current_time + check_step_size(step_size))

    def _snapshot_core(self, core: Any) -> None:
        """Nothing beyond the variables: the reference is a function of time."""
        return None
