"""PythonFMU adapter of the plant: FMI variables <-> :class:`stewart_fmu.model.plant.Plant`.

It only translates; the physics is in :mod:`stewart_fmu.model`.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.fmu.base import CoreSlave, shipped_library
from stewart_fmu.fmu.resources import MODEL_LIBRARY, compile_model, load_model, load_resource_library
from stewart_fmu.fmu.variables import DeclaredGroup, Variable, group, platform_parameter_variables
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant, compile_step, load_step
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    POSE_UNITS,
    RATE_NAMES,
    RATE_UNITS,
    WRENCH_NAMES,
    WRENCH_UNITS,
)

_INITIAL_POSE = tuple(f"{name}0" for name in POSE_NAMES)
_INITIAL_RATES = tuple(f"{name}0" for name in RATE_NAMES)
_STROKE_POLICY = "stroke_limit_is_error"
COMPILED_STEP_LIBRARY = "plant_step.so"
"""File name, in the FMU's resources, of the compiled plant step (built by `make fmus`)."""


def _variables() -> list[Variable]:
    return [
        *group(FORCE_NAMES, "input", "N", "Force of actuator {index} along its leg (positive pushes away)"),
        *group(
            WRENCH_NAMES,
            "input",
            WRENCH_UNITS,
            "External wrench component {name} on the platform centre, in the base frame (a payload's or a push)",
        ),
        *group(POSE_NAMES, "output", POSE_UNITS, "Platform pose coordinate {name} in the base frame"),
        *group(RATE_NAMES, "output", RATE_UNITS, "Time derivative {name} of a pose coordinate"),
        *group(LEG_NAMES, "output", "m", "Length of leg {index}, base joint to platform joint"),
        *group(LEG_RATE_NAMES, "output", "m/s", "Rate of extension of leg {index}"),
        *group(_INITIAL_POSE, "parameter", POSE_UNITS, "Initial value of the pose coordinate {name}", HOME_POSE),
        *group(_INITIAL_RATES, "parameter", RATE_UNITS, "Initial value of the rate {name}"),
        *platform_parameter_variables(),
        Variable(
            _STROKE_POLICY,
            "parameter",
            True,
            "",
            "A step that takes a leg out of [L_min, L_max] fails with fmi2Error (true) or logs a warning (false)",
        ),
    ]


def _weak_warning(slave: Fmi2Slave) -> Callable[[str], None]:
    """Log a warning on ``slave`` without keeping it alive (no reference cycle through the plant)."""
    reference = weakref.ref(slave)

    def warn(message: str) -> None:
        instance = reference()
        if instance is not None:
            instance.log(message, Fmi2Status.warning)

    return warn


class StewartPlatform(CoreSlave):
    """Stewart platform plant: improved Lagrangian dynamics, leg forces in, pose and legs out."""

    description = "6-DOF Stewart platform with pod spin and joint friction (improved Lagrangian model)"
    VARIABLES = tuple(_variables())
    CORE_NAME = "plant"
    OUTPUTS_IN_INITIALIZATION = True

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.platform_parameters = DeclaredGroup(PlatformParameters, self.values)
        self._functions: StewartModel | None = None  # loaded once per instance, at the first initialization
        self._step_function: Any = None

    def _publish_initial(self, core: Plant) -> None:
        for names, values in (
            (POSE_NAMES, core.pose),
            (RATE_NAMES, core.rates),
            (LEG_NAMES, core.leg_lengths),
            (LEG_RATE_NAMES, core.leg_rates),
        ):
            self.values.update(zip(names, (float(v) for v in values), strict=True))

    def _compiled_step(self) -> Any:
        """The compiled plant step shipped in the FMU's resources, or None (then uncompiled)."""
        return load_resource_library(self, COMPILED_STEP_LIBRARY, lambda path: load_step(Path(path)))

    def _make_core(self) -> Plant:
        """The model (CasADi functions) and the initial state from the parameters."""
        if self._functions is None:
            self._functions = load_model(self)
            self._step_function = self._compiled_step()
        return Plant(
            StewartPlatformModel(self.platform_parameters.read(), functions=self._functions),
            q0=[self.values[name] for name in _INITIAL_POSE],
            qd0=[self.values[name] for name in _INITIAL_RATES],
            stroke_is_error=bool(self.values[_STROKE_POLICY]),
            warn=_weak_warning(self),
            step_function=self._step_function,
        )

    def _apply_parameter_changes(self, core: Plant) -> None:
        """Tunable parameters: compare the raw values (cheap); validate and apply only changes."""
        if self.platform_parameters.changed():
            core.model.set_parameters(self.platform_parameters.read())

    def _step_core(self, core: Plant, current_time: float, step_size: float) -> None:
        """Advance the plant by ``step_size`` (s) with the input forces and wrench held."""
        core.time = current_time
        values = self.values
        core.step([values[name] for name in FORCE_NAMES], step_size, [values[name] for name in WRENCH_NAMES])
        self._publish_initial(core)

    @classmethod
    def compiled_libraries(cls, cache: Path) -> dict[str, Path]:
        """The plant's RK4 step and the model's functions as compiled C (cached by content in ``cache``)."""
        model = StewartModel()
        return {
            **shipped_library("StewartPlatform", "plant step", COMPILED_STEP_LIBRARY, compile_step(model, cache)),
            **shipped_library("StewartPlatform", "model functions", MODEL_LIBRARY, compile_model(cache, model)),
        }

    def _release(self) -> None:
        self._functions = None
        self._step_function = None
