"""The native twins of the PythonFMU FMUs, one row each: the C model, the CasADi functions it calls, its indices.

A twin has the PythonFMU FMU's variable table (so every name, unit, description, causality,
variability, start and value reference is the same); its C model (``<model>_model.c``, see
``model.h``) calls CasADi's generated C for every model function (``<model>_functions.c``,
generated here from the same CasADi expressions the Python core evaluates).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca

from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.pid import MAX_LEG_RATE, MEASUREMENT_MARGIN, PidSettings
from stewart_fmu.fmu.disturbance_fmu import Disturbance
from stewart_fmu.fmu.nmpc_fmu import NMPC
from stewart_fmu.fmu.pid_fmu import PID
from stewart_fmu.fmu.sensors_fmu import MEASURED, Sensors
from stewart_fmu.fmu.stewart_platform_fmu import StewartPlatform
from stewart_fmu.fmu.trajectory_fmu import Trajectory
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import rk4_step_function
from stewart_fmu.model.platform import HOME_POSE
from stewart_fmu.names import (
    DISTURBANCE_NAMES,
    DISTURBANCE_RATE_NAMES,
    ESTIMATE_NAMES,
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    PLANT_OUTPUT_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
    WRENCH_NAMES,
)
from stewart_fmu.native.nmpc_declaration import nmpc_declaration
from stewart_fmu.signals.disturbance import AMPLITUDE_NAMES, DisturbanceSettings
from stewart_fmu.signals.sensors import SensorSettings
from stewart_fmu.trajectories import TRAJECTORIES

Indices = dict[str, int]


def run_of(names: list[str], group: tuple[str, ...]) -> int:
    """The value reference of ``group``'s first variable; its variables must follow one another."""
    start = names.index(group[0])
    if names[start : start + len(group)] != list(group):
        raise RuntimeError(f"the variables {group[0]} .. {group[-1]} are not in one run")
    return start


def _home_legs(model: StewartModel) -> ca.Function:
    p = ca.MX.sym("p", model.n_params)
    return ca.Function("native_home_legs", [p], [model.leg_vectors(ca.DM(HOME_POSE), p)])


def plant_functions() -> list[ca.Function]:
    """The plant's step (RK4, the forces and the wrench held), leg lengths and rates, legs at home.

    And the forward derivatives of the first two in one direction (``fwd1_native_step``,
    ``fwd1_native_outputs``: CasADi's forward mode, for the directional derivatives of the
    outputs after a step).
    """
    model = StewartModel()
    step = rk4_step_function(model)
    x, force, wrench = ca.MX.sym("x", 12), ca.MX.sym("F", 6), ca.MX.sym("w", 6)
    p, h = ca.MX.sym("p", model.n_params), ca.MX.sym("h")
    q, qd = x[:6], x[6:]
    native_step = ca.Function("native_step", [x, force, wrench, p, h], [step(x, force, wrench, p, h)])
    native_outputs = ca.Function("native_outputs", [x, p], [model.leg_lengths(q, p), model.leg_rates(q, qd, p)])
    return [native_step, native_outputs, _home_legs(model), native_step.forward(1), native_outputs.forward(1)]


def pid_functions() -> list[ca.Function]:
    """The PID's inverse kinematics (the reference leg lengths) and the legs at home."""
    model = StewartModel()
    q, p = ca.MX.sym("q", 6), ca.MX.sym("p", model.n_params)
    return [ca.Function("native_leg_lengths", [q, p], [model.leg_lengths(q, p)]), _home_legs(model)]


def trajectory_functions() -> list[ca.Function]:
    """Each trajectory's pose and rate at time ``t`` (s), its amplitudes scaled: ``native_reference_<k>``."""
    t, scale = ca.SX.sym("t"), ca.SX.sym("scale")
    functions = []
    for number, trajectory in enumerate(TRAJECTORIES.values(), start=1):
        pose, rate = trajectory.symbolic(t, scale)
        functions.append(ca.Function(f"native_reference_{number}", [t, scale], [pose, rate]))
    return functions


def nmpc_functions() -> list[ca.Function]:
    """Every function of the NMPC's prediction model (:meth:`NmpcFunctions.all`), as its PythonFMU twin has them."""
    return NmpcFunctions.build().all()


_BODIES = ("I_platform_xx", "I_platform_yy", "I_platform_zz", "I_pod_axial", "I_pod_transverse")


def _plant_indices(names: list[str]) -> Indices:
    initial = tuple(f"{name}0" for name in POSE_NAMES + RATE_NAMES)
    named = (
        "L_min",
        "L_max",
        "d_lower_pod",
        "d_upper_pod",
        *_BODIES,
    )
    return {
        "VR_FORCES": run_of(names, FORCE_NAMES),
        "VR_WRENCH": run_of(names, WRENCH_NAMES),
        "VR_STATE": run_of(names, POSE_NAMES + RATE_NAMES),
        "VR_LEGS": run_of(names, LEG_NAMES),
        "VR_LEG_RATES": run_of(names, LEG_RATE_NAMES),
        "VR_INITIAL": run_of(names, initial),
        "VR_STROKE_POLICY": names.index("stroke_limit_is_error"),
        **{f"VR_{name}": names.index(name) for name in named},
    }


def _pid_indices(names: list[str]) -> Indices:
    return {
        "VR_REFERENCE": run_of(names, REFERENCE_POSE_NAMES),
        "VR_LEGS": run_of(names, LEG_NAMES),
        "VR_LEG_RATES": run_of(names, LEG_RATE_NAMES),
        "VR_FORCES": run_of(names, FORCE_NAMES),
        **{f"VR_{name}": names.index(name) for name in (*PidSettings.names(), "L_min", "L_max")},
    }


def _trajectory_indices(names: list[str]) -> Indices:
    return {
        "VR_POSE": run_of(names, REFERENCE_POSE_NAMES),
        "VR_RATE": run_of(names, REFERENCE_RATE_NAMES),
        "VR_NAME": names.index("trajectory"),
        "VR_NUMBER": names.index("trajectory_number"),
        "VR_SCALE": names.index("amplitude_scale"),
    }


def _disturbance_indices(names: list[str]) -> Indices:
    return {
        "VR_WRENCH": run_of(names, WRENCH_NAMES),
        "VR_AMPLITUDES": run_of(names, AMPLITUDE_NAMES),
        **{f"VR_{spec.name}": names.index(spec.name) for spec in dataclasses.fields(DisturbanceSettings)},
    }


def _sensors_indices(names: list[str]) -> Indices:
    return {
        "VR_TRUE": run_of(names, PLANT_OUTPUT_NAMES),
        "VR_MEASURED": run_of(names, MEASURED),
        **{f"VR_{spec.name}": names.index(spec.name) for spec in dataclasses.fields(SensorSettings)},
    }


def _nmpc_indices(names: list[str]) -> Indices:
    outputs = ("loop_delay", "loop_delay_found", "reference_lead", "solve_time", "preparation_time", "status")
    return {
        "VR_REFERENCE": run_of(names, REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES),
        "VR_MEASURED": run_of(names, POSE_NAMES + RATE_NAMES),
        "VR_LEGS": run_of(names, LEG_NAMES),
        "VR_LEG_RATES": run_of(names, LEG_RATE_NAMES),
        "VR_FORCES": run_of(names, FORCE_NAMES),
        "VR_DISTURBANCE": run_of(names, DISTURBANCE_NAMES),
        "VR_DISTURBANCE_RATE": run_of(names, DISTURBANCE_RATE_NAMES),
        "VR_ESTIMATE": run_of(names, ESTIMATE_NAMES),
        **{f"VR_{name}": names.index(name) for name in outputs},
        **{f"VR_{name}": names.index(name) for name in NmpcSettings.names()},
        **{f"VR_{name}": names.index(name) for name in ("L_min", "L_max", "d_lower_pod", "d_upper_pod", *_BODIES)},
    }


def _sensors_sizes() -> list[str]:
    delay = next(spec for spec in dataclasses.fields(SensorSettings) if spec.name == "delay_samples").metadata["high"]
    return [f"#define N_CHANNELS {len(PLANT_OUTPUT_NAMES)}", f"#define MAX_DELAY {int(delay)}"]


def _trajectory_names() -> list[str]:
    quoted = ", ".join(f'"{name}"' for name in TRAJECTORIES)
    return [
        f"#define N_TRAJECTORIES {len(TRAJECTORIES)}",
        f"static const char *const TRAJECTORY_NAMES[N_TRAJECTORIES] = {{{quoted}}};",
        f'#define TRAJECTORY_LIST "{", ".join(TRAJECTORIES)}"',
        "#define REFERENCE_FUNCTIONS " + ", ".join(f"native_reference_{k}" for k in range(1, len(TRAJECTORIES) + 1)),
        "#define REFERENCE_WORK " + ", ".join(f"native_reference_{k}_work" for k in range(1, len(TRAJECTORIES) + 1)),
    ]


def _pid_limits() -> list[str]:
    return [f"#define MEASUREMENT_MARGIN {MEASUREMENT_MARGIN!r}", f"#define MAX_LEG_RATE {MAX_LEG_RATE!r}"]


@dataclass(frozen=True)
class NativeTwin:
    """One PythonFMU FMU's native twin.

    Attributes
    ----------
    twin : str
        The PythonFMU FMU's model identifier (its ``modelDescription.xml`` is the starting point).
    slave : type
        Its adapter class: the variable table.
    model : str
        The C model's stem: ``<model>_model.c`` and ``<model>_model.h``.
    core_name : str
        What the model is called in messages ("plant", "PID", "trajectory").
    functions : callable or None
        The CasADi functions the model calls (generated into ``<model>_functions.c``); None for
        a model that calls none.
    indices : callable
        ``names -> {macro: value reference}``: the variables the model reads by name.
    declared : tuple of type
        The dataclasses declaring its parameters (their ranges, and which bound is open).
    platform : bool
        Whether it has platform parameters (then ``platform.c`` and the default parameter vector).
    derivatives : bool
        Whether it provides directional derivatives.
    extra : callable
        More lines for ``variables.h``.
    noise : bool
        Whether it draws numpy's normal deviates (then ``noise.c`` and numpy's ziggurat tables).
    sources : tuple of str
        More hand-written C beside this module that the model calls (each ``.c`` with its ``.h``).
    daqp : bool
        Whether it solves QPs with DAQP (whose C sources it then carries).
    headers : callable or None
        ``names -> {file name: text}``: more generated headers (the NMPC's declaration).
    owns_memory : bool
        Whether its model keeps state outside the core's snapshot (``MODEL_OWNS_MEMORY``, model.h).
    shared_object : bool
        Whether its generated C is compiled as its PythonFMU twin's library compiles it (one cached
        object for both: the NMPC's functions take gcc over a minute).

    """

    twin: str
    slave: type
    model: str
    core_name: str
    functions: Callable[[], list[ca.Function]] | None
    indices: Callable[[list[str]], Indices]
    declared: tuple[type, ...] = ()
    platform: bool = False
    derivatives: bool = False
    extra: Callable[[], list[str]] = field(default=list)
    noise: bool = False
    sources: tuple[str, ...] = ()
    daqp: bool = False
    headers: Callable[[list[str]], dict[str, str]] | None = None
    owns_memory: bool = False
    shared_object: bool = False


TWINS: dict[str, NativeTwin] = {
    twin.twin: twin
    for twin in (
        NativeTwin(
            "StewartPlatform",
            StewartPlatform,
            "plant",
            "plant",
            plant_functions,
            _plant_indices,
            (PlatformParameters,),
            platform=True,
            derivatives=True,
        ),
        NativeTwin(
            "PID",
            PID,
            "pid",
            "PID",
            pid_functions,
            _pid_indices,
            (PidSettings, PlatformParameters),
            True,
            False,
            _pid_limits,
        ),
        NativeTwin(
            "Trajectory",
            Trajectory,
            "trajectory",
            "trajectory",
            trajectory_functions,
            _trajectory_indices,
            extra=_trajectory_names,
        ),
        NativeTwin(
            "Disturbance",
            Disturbance,
            "disturbance",
            "disturbance",
            None,
            _disturbance_indices,
            (DisturbanceSettings,),
            noise=True,
        ),
        NativeTwin(
            "Sensors",
            Sensors,
            "sensors",
            "sensors",
            None,
            _sensors_indices,
            (SensorSettings,),
            extra=_sensors_sizes,
            noise=True,
        ),
        NativeTwin(
            "NMPC",
            NMPC,
            "nmpc",
            "NMPC",
            nmpc_functions,
            _nmpc_indices,
            (NmpcSettings, PlatformParameters),
            platform=True,
            sources=("nmpc_controller", "nmpc_rti", "nmpc_estimate", "nmpc_search", "nmpc_linalg"),
            daqp=True,
            headers=lambda names: {"nmpc_declaration.h": nmpc_declaration(names)},
            owns_memory=True,
            shared_object=True,
        ),
    )
}
