"""PythonFMU adapter of the NMPC (:mod:`stewart_fmu.control.nmpc`).

Its parameters are every weight, bound and the horizon (:class:`NmpcSettings`) and the
prediction model's own copy of the platform parameters, so that model mismatch can be
studied by setting them apart from the plant's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pythonfmu.enums import Fmi2Status

from stewart_fmu.control import kalman
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_FILE, LIBRARY_NAME, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.errors import ParameterError
from stewart_fmu.fmu.base import CoreSlave, shipped_library
from stewart_fmu.fmu.resources import load_resource_library
from stewart_fmu.fmu.variables import (
    DeclaredGroup,
    Variable,
    declared_variables,
    group,
    platform_parameter_variables,
)
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.names import (
    DISTURBANCE_NAMES,
    DISTURBANCE_RATE_NAMES,
    ESTIMATE_NAMES,
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    POSE_UNITS,
    RATE_NAMES,
    RATE_UNITS,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)

_SOLVE_TIME = "solve_time"
_PREPARATION_TIME = "preparation_time"
_STATUS = "status"
_LOOP_DELAY = "loop_delay"
_DELAY_FOUND = "loop_delay_found"
_REFERENCE_LEAD = "reference_lead"
_MEASURED = (*POSE_NAMES, *RATE_NAMES)


def _variables() -> list[Variable]:
    return [
        *group(REFERENCE_POSE_NAMES, "input", POSE_UNITS, "Reference pose coordinate {name}"),
        *group(REFERENCE_RATE_NAMES, "input", RATE_UNITS, "Reference rate {name}"),
        *group(POSE_NAMES, "input", POSE_UNITS, "Measured pose coordinate {name}"),
        *group(RATE_NAMES, "input", RATE_UNITS, "Measured rate {name}"),
        *group(LEG_NAMES, "input", "m", "Measured length of leg {index} (read when legs_only is true)"),
        *group(LEG_RATE_NAMES, "input", "m/s", "Measured extension rate of leg {index} (read when legs_only is true)"),
        *group(FORCE_NAMES, "output", "N", "Force command for actuator {index}"),
        *group(
            DISTURBANCE_NAMES,
            "output",
            "N",
            "Estimated disturbance force on leg {index}: what the prediction adds to its force (offset_free)",
        ),
        *group(DISTURBANCE_RATE_NAMES, "output", "N/s", "Estimated rate of the disturbance force on leg {index}"),
        *group(
            ESTIMATE_NAMES,
            "output",
            POSE_UNITS + RATE_UNITS,
            "The Kalman filter's estimate of {name} at the last measurement's instant (offset_free)",
        ),
        Variable(_LOOP_DELAY, "output", 0, "", "Loop delay predicted with (samples): input_delay, or the one found"),
        Variable(
            _DELAY_FOUND,
            "output",
            0,
            "",
            "Loop delay whose one-step predictions fit the measurements best (samples, held with hysteresis)",
        ),
        Variable(
            _REFERENCE_LEAD,
            "output",
            0,
            "",
            "Samples the reference preview starts ahead (2 in Jacobi order: the reference and the forces are late)",
        ),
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


class NMPC(CoreSlave):
    """Nonlinear MPC of the Stewart platform (eqs. 12-17 of the paper), one real-time iteration per step.

    Each step is the iteration's feedback phase (the forces from the inputs, ``solve_time``)
    followed by the preparation phase of the next step (``preparation_time``).
    """

    description = "NMPC of the Stewart platform: improved dynamic model, soft output and hard force bounds"
    VARIABLES = tuple(_variables())
    CORE_NAME = "NMPC"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.settings = DeclaredGroup(NmpcSettings, self.values)
        self.model_parameters = DeclaredGroup(PlatformParameters, self.values)

    def _make_core(self) -> Nmpc:
        """Check the settings and model parameters, load the compiled functions, prepare the first step."""
        settings, parameters = self.settings.read(), self.model_parameters.read()
        functions = load_resource_library(self, LIBRARY_FILE, NmpcFunctions.load)
        controller = Nmpc(settings, parameters, functions)
        self._prepare(controller)
        return controller

    @classmethod
    def compiled_libraries(cls, cache: Path) -> dict[str, Path]:
        """The prediction model's functions as compiled C (cached by content in ``cache``)."""
        built = compile_function(NmpcFunctions.build().all(), cache, LIBRARY_NAME)
        return shipped_library("NMPC", "prediction model", LIBRARY_FILE, built)

    def _prepare(self, controller: Nmpc) -> None:
        """The first step's preparation, from the inputs set in initialization mode.

        A host that sets none leaves the start values (no reachable reference): the first step
        then starts cold, which only makes it slower.
        """
        values = self.values
        try:
            controller.prepare(
                self._measurement(controller),
                [values[name] for name in REFERENCE_POSE_NAMES],
                [values[name] for name in REFERENCE_RATE_NAMES],
            )
        except ParameterError as error:
            self.log(f"first step not prepared from the initial inputs ({error}): it starts cold")

    def _measurement(self, core: Nmpc) -> list[float]:
        """The measured state: the pose inputs, or with ``legs_only`` the pose found from the leg inputs."""
        values = self.values
        if core.settings.legs_only:
            return core.state_from_legs(
                [values[name] for name in LEG_NAMES], [values[name] for name in LEG_RATE_NAMES]
            ).tolist()
        return [values[name] for name in _MEASURED]

    def _apply_parameter_changes(self, core: Nmpc) -> None:
        """Tunable settings and model parameters: validated and applied only when they changed."""
        if self.settings.changed():
            core.set_settings(self.settings.read())
        if self.model_parameters.changed():
            core.set_parameters(self.model_parameters.read())

    def _step_core(self, core: Nmpc, current_time: float, step_size: float) -> None:
        """One control step from the inputs set now (its forces are for the next step)."""
        values = self.values
        result = core.step(
            self._measurement(core),
            [values[name] for name in REFERENCE_POSE_NAMES],
            [values[name] for name in REFERENCE_RATE_NAMES],
            step_size,
        )
        values.update(zip(FORCE_NAMES, (float(f) for f in result.force), strict=True))
        memory = core.memory
        values.update(zip(DISTURBANCE_NAMES, (float(d) for d in memory.disturbance), strict=True))
        estimate = memory.estimate
        values.update(zip(DISTURBANCE_RATE_NAMES, (float(r) for r in estimate[kalman.RATE]), strict=True))
        values.update(zip(ESTIMATE_NAMES, (float(x) for x in estimate[kalman.STATE]), strict=True))
        values[_LOOP_DELAY] = int(memory.loop_delay)
        values[_DELAY_FOUND] = int(memory.delay_found)
        values[_REFERENCE_LEAD] = core.reference_lead()
        values[_SOLVE_TIME] = result.solve_time
        values[_STATUS] = int(result.status)
        if result.message:  # the QP failed, or a first step's plan did not converge
            self.log(result.message, Fmi2Status.warning)
        # The forces are set: what is left of this step is the next one's preparation.
        values[_PREPARATION_TIME] = core.prepare_next()
