"""PythonFMU adapter of the NMPC (:mod:`stewart_fmu.control.nmpc`).

Its parameters are every weight, bound and the horizon (:class:`NmpcSettings`) and the
prediction model's own copy of the platform parameters, so that model mismatch can be
studied by setting them apart from the plant's. No module-level state: one Python
interpreter serves every FMU instance in a process.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_FILE, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.errors import ParameterError
from stewart_fmu.fmu.guard import run_guarded
from stewart_fmu.fmu.resources import load_resource_library
from stewart_fmu.fmu.state import capture, restore
from stewart_fmu.fmu.variables import (
    DeclaredGroup,
    Variable,
    declared_variables,
    group,
    platform_parameter_variables,
    register_variables,
)
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import FORCE_NAMES, POSE_NAMES, POSE_UNITS, RATE_NAMES, RATE_UNITS
from stewart_fmu.trajectories import REFERENCE_POSE_NAMES, REFERENCE_RATE_NAMES

_SOLVE_TIME = "solve_time"
_PREPARATION_TIME = "preparation_time"
_STATUS = "status"


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "input", POSE_UNITS, "Reference pose coordinate {name}"),
        *group(REFERENCE_RATE_NAMES, "input", RATE_UNITS, "Reference rate {name}"),
        *group(POSE_NAMES, "input", POSE_UNITS, "Measured pose coordinate {name}"),
        *group(RATE_NAMES, "input", RATE_UNITS, "Measured rate {name}"),
        *group(FORCE_NAMES, "output", "N", "Force command for actuator {index}"),
        Variable(_SOLVE_TIME, "output", 0.0, "s", "Wall time of the last step's feedback phase, inputs to forces"),
        Variable(
            _PREPARATION_TIME,
            "output",
            0.0,
            "s",
            "Wall time of the preparation phase that followed it (the next step's work that needs no measurement)",
        ),
        Variable(_STATUS, "output", 0, "", "0: QP solved; 1: QP failed, the shifted previous plan was applied"),
        *declared_variables(NmpcSettings),
        *platform_parameter_variables(),
    ]


class NMPC(Fmi2Slave):
    """Nonlinear MPC of the Stewart platform (eqs. 12-17 of the paper), one real-time iteration per step.

    Each step is the iteration's feedback phase (the forces from the inputs, ``solve_time``)
    followed by the preparation phase of the next step (``preparation_time``).
    """

    author = "stewart-fmu"
    description = "NMPC of the Stewart platform: improved dynamic model, soft output and hard force bounds"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    VARIABLES: tuple[Variable, ...] = tuple(_variables())

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {}
        register_variables(self, self.VARIABLES, self.values)
        self.settings = DeclaredGroup(NmpcSettings, self.values)
        self.model_parameters = DeclaredGroup(PlatformParameters, self.values)
        self.controller: Nmpc | None = None

    def _initialize(self) -> None:
        settings, parameters = self.settings.read(), self.model_parameters.read()
        functions = load_resource_library(self, LIBRARY_FILE, NmpcFunctions.load)
        self.controller = Nmpc(settings, parameters, functions)
        self._prepare(self.controller)

    def _prepare(self, controller: Nmpc) -> None:
        """The first step's preparation, from the inputs set in initialization mode.

        A host that sets none leaves the start values (no reachable reference): the first step
        then starts cold, which only makes it slower.
        """
        values = self.values
        try:
            controller.prepare(
                [values[name] for name in (*POSE_NAMES, *RATE_NAMES)],
                [values[name] for name in REFERENCE_POSE_NAMES],
                [values[name] for name in REFERENCE_RATE_NAMES],
            )
        except ParameterError as error:
            self.log(f"first step not prepared from the initial inputs ({error}): it starts cold", debug=True)

    def _apply_parameter_changes(self, controller: Nmpc) -> None:
        """Tunable settings and model parameters: validated and applied only when they changed."""
        if self.settings.changed():
            controller.set_settings(self.settings.read())
        if self.model_parameters.changed():
            controller.set_parameters(self.model_parameters.read())

    def _step(self, step_size: float) -> None:
        controller = self.controller
        if controller is None:
            raise ParameterError("the NMPC is not initialized (fmi2ExitInitializationMode failed)")
        self._apply_parameter_changes(controller)
        values = self.values
        result = controller.step(
            [values[name] for name in (*POSE_NAMES, *RATE_NAMES)],
            [values[name] for name in REFERENCE_POSE_NAMES],
            [values[name] for name in REFERENCE_RATE_NAMES],
            step_size,
        )
        values.update(zip(FORCE_NAMES, (float(f) for f in result.force), strict=True))
        values[_SOLVE_TIME] = result.solve_time
        values[_STATUS] = int(result.status)
        if result.status:
            self.log(result.message, Fmi2Status.warning)
        # The forces are set: what is left of this step is the next one's preparation.
        values[_PREPARATION_TIME] = controller.prepare_next()

    def _get_fmu_state(self) -> dict:
        """Every variable and the controller's plan, predicted states, bias, warm start and preparation."""
        return capture(self, self.values, lambda: None if self.controller is None else self.controller.snapshot())

    def _set_fmu_state(self, state: dict) -> None:
        restore(self, self.values, state, self._restore_core)

    def _restore_core(self, core: dict | None) -> None:
        controller = self.controller
        if core is None:
            return
        if controller is None:
            raise ParameterError("fmi2SetFMUstate: restore a running NMPC's state into an initialized instance")
        self._apply_parameter_changes(controller)
        controller.restore(core)

    def exit_initialization_mode(self) -> None:
        """Check the settings and model parameters, load the compiled functions, prepare the first step."""
        run_guarded(self, "fmi2ExitInitializationMode", self._initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One control step from the inputs set now (its forces are for the next step)."""
        return run_guarded(self, "fmi2DoStep", lambda: self._step(step_size))

    def terminate(self) -> None:
        """Release the CasADi objects."""
        self.controller = None
