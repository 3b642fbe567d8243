"""PythonFMU adapter of the joint-space PID (:mod:`stewart_fmu.control.pid`).

Its parameters are the gains and the platform geometry that its inverse kinematics uses.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stewart_fmu.control.pid import Pid, PidSettings
from stewart_fmu.fmu.base import CoreSlave, shipped_library
from stewart_fmu.fmu.resources import MODEL_LIBRARY, compile_model, load_model
from stewart_fmu.fmu.variables import (
    DeclaredGroup,
    Variable,
    declared_variables,
    group,
    platform_parameter_variables,
)
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import GEOMETRY_NAMES, PlatformParameters
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, LEG_RATE_NAMES, POSE_UNITS, REFERENCE_POSE_NAMES


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "input", POSE_UNITS, "Reference pose coordinate {name}"),
        *group(LEG_NAMES, "input", "m", "Measured length of leg {index}"),
        *group(LEG_RATE_NAMES, "input", "m/s", "Measured rate of extension of leg {index}"),
        *group(FORCE_NAMES, "output", "N", "Force command for actuator {index}"),
        *declared_variables(PidSettings),
        *platform_parameter_variables(GEOMETRY_NAMES),
    ]


class PID(CoreSlave):
    """PID in joint space: reference pose -> inverse kinematics -> one PID loop per leg."""

    description = "Joint-space PID of the Stewart platform (the paper's gains kp=200, ki=800, kd=10)"
    VARIABLES = tuple(_variables())
    CORE_NAME = "PID"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.gains = DeclaredGroup(PidSettings, self.values)
        self.geometry = DeclaredGroup(PlatformParameters, self.values)
        self._functions: StewartModel | None = None  # loaded once per instance, at the first initialization

    def _make_core(self) -> Pid:
        """Check the gains and the geometry; the integrators start at zero."""
        if self._functions is None:
            self._functions = load_model(self)
        return Pid(self.gains.read(), StewartPlatformModel(self.geometry.read(), functions=self._functions))

    @classmethod
    def compiled_libraries(cls, cache: Path) -> dict[str, Path]:
        """The model's functions (inverse and forward kinematics) as compiled C (cached by content in ``cache``)."""
        return shipped_library("PID", "model functions", MODEL_LIBRARY, compile_model(cache))

    def _release(self) -> None:
        self._functions = None

    def _apply_parameter_changes(self, core: Pid) -> None:
        """Tunable gains and geometry: validated and applied only when they changed."""
        if self.gains.changed():
            core.settings = self.gains.read()
        if self.geometry.changed():
            core.model.set_parameters(self.geometry.read())

    def _step_core(self, core: Pid, current_time: float, step_size: float) -> None:
        """The forces for the next step from the inputs set now."""
        values = self.values
        force = core.step(
            [values[name] for name in REFERENCE_POSE_NAMES],
            [values[name] for name in LEG_NAMES],
            [values[name] for name in LEG_RATE_NAMES],
            step_size,
        )
        values.update(zip(FORCE_NAMES, (float(f) for f in force), strict=True))
