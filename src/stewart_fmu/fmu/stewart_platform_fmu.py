"""PythonFMU adapter of the plant: FMI variables <-> :class:`stewart_fmu.model.plant.Plant`.

It only translates; the physics is in :mod:`stewart_fmu.model`. No module-level state: one
Python interpreter serves every FMU instance in a process.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.errors import ParameterError
from stewart_fmu.fmu.guard import run_guarded
from stewart_fmu.fmu.resources import load_resource_library
from stewart_fmu.fmu.state import capture, restore
from stewart_fmu.fmu.variables import (
    DeclaredGroup,
    Variable,
    group,
    platform_parameter_variables,
    register_variables,
)
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant, load_step
from stewart_fmu.model.platform import (
    FORCE_NAMES,
    HOME_POSE,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    POSE_UNITS,
    RATE_NAMES,
    RATE_UNITS,
    StewartPlatformModel,
)

_INITIAL_POSE = tuple(f"{name}0" for name in POSE_NAMES)
_INITIAL_RATES = tuple(f"{name}0" for name in RATE_NAMES)
_STROKE_POLICY = "stroke_limit_is_error"
COMPILED_STEP_LIBRARY = "plant_step.so"
"""File name, in the FMU's resources, of the compiled plant step (built by `make fmus`)."""


def _variables() -> list[Variable]:
    return [
        *group(FORCE_NAMES, "input", "N", "Force of actuator {index} along its leg (positive pushes away)"),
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


class StewartPlatform(Fmi2Slave):
    """Stewart platform plant: improved Lagrangian dynamics, leg forces in, pose and legs out."""

    author = "stewart-fmu"
    description = "6-DOF Stewart platform with pod spin and joint friction (improved Lagrangian model)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    VARIABLES: tuple[Variable, ...] = tuple(_variables())

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {}
        register_variables(self, self.VARIABLES, self.values, self._initial_outputs)
        self.plant: Plant | None = None
        self.platform_parameters = DeclaredGroup(PlatformParameters, self.values)
        self._functions: StewartModel | None = None  # built once: about 1 s
        self._step_function: Any = None
        self._initializing = False
        self._initial_key: tuple[Any, ...] | None = None

    def _publish(self) -> None:
        plant = self.plant
        for names, values in (
            (POSE_NAMES, plant.pose),
            (RATE_NAMES, plant.rates),
            (LEG_NAMES, plant.leg_lengths),
            (LEG_RATE_NAMES, plant.leg_rates),
        ):
            self.values.update(zip(names, (float(v) for v in values), strict=True))

    def _compiled_step(self) -> Any:
        """The compiled plant step shipped in the FMU's resources, or None (then uncompiled)."""
        return load_resource_library(self, COMPILED_STEP_LIBRARY, lambda path: load_step(Path(path)))

    def _initial_outputs(self) -> None:
        """In initialization mode, outputs are the initial state for the parameters set so far.

        Hosts such as fmpy's container FMU read them there, before fmi2ExitInitializationMode;
        a bad parameter is reported by fmi2ExitInitializationMode, not here.
        """
        if not self._initializing:
            return
        key = tuple(self.values[v.name] for v in self.VARIABLES if v.causality == "parameter")
        if key == self._initial_key:
            return
        try:
            self._build_plant()
            self._initial_key = key
        except Exception:  # noqa: BLE001, S110 - reported with fmi2Error by fmi2ExitInitializationMode
            pass

    def _build_plant(self) -> None:
        if self._functions is None:
            self._functions = StewartModel()
            self._step_function = self._compiled_step()
        self.plant = Plant(
            StewartPlatformModel(self.platform_parameters.read(), functions=self._functions),
            q0=[self.values[name] for name in _INITIAL_POSE],
            qd0=[self.values[name] for name in _INITIAL_RATES],
            stroke_is_error=bool(self.values[_STROKE_POLICY]),
            warn=_weak_warning(self),
            step_function=self._step_function,
        )
        self._publish()

    def _initialize(self) -> None:
        self._initializing = False
        self._build_plant()

    def _apply_parameter_changes(self) -> None:
        """Tunable parameters: compare the raw values (cheap); validate and apply only changes."""
        if self.platform_parameters.changed():
            self.plant.model.set_parameters(self.platform_parameters.read())

    def _step(self, current_time: float, step_size: float) -> None:
        if self.plant is None:
            raise ParameterError("the plant is not initialized (fmi2ExitInitializationMode failed or was not called)")
        self._apply_parameter_changes()
        self.plant.time = current_time
        self.plant.step([self.values[name] for name in FORCE_NAMES], step_size)
        self._publish()

    def _get_fmu_state(self) -> dict:
        """Every variable and the plant's state vector and time."""
        return capture(self, self.values, lambda: None if self.plant is None else self.plant.snapshot())

    def _set_fmu_state(self, state: dict) -> None:
        restore(self, self.values, state, self._restore_core)

    def _restore_core(self, core: dict | None) -> None:
        if core is None:
            return  # saved before initialization: the variables are all there is
        if self.plant is None:
            raise ParameterError("fmi2SetFMUstate: restore a running plant's state into an initialized instance")
        self._apply_parameter_changes()
        self.plant.restore(core)

    def enter_initialization_mode(self) -> None:
        """From here until fmi2ExitInitializationMode, outputs follow the parameters as they are set."""
        self._initializing = True

    def exit_initialization_mode(self) -> None:
        """Build the model (CasADi functions) and set the initial state from the parameters."""
        run_guarded(self, "fmi2ExitInitializationMode", self._initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance the plant by ``step_size`` (s) with the input forces held."""
        return run_guarded(self, "fmi2DoStep", lambda: self._step(current_time, step_size))

    def terminate(self) -> None:
        """Release the CasADi objects (hosts that are not Python can crash at exit otherwise)."""
        self.plant = None
        self._functions = None
        self._step_function = None
