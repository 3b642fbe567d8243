"""The robustness cases: each trajectory and controller off the nominal case, as scenarios.

A case changes one thing against the reference scenarios: the plant's payload and friction,
an external wrench (a step, a sine), sensor noise on leg encoders, a leg-encoder-only
measurement, the Jacobi step order, a measurement delay; or several at once (``combined``).
The scenarios ``<trajectory>_<case>_<controller>`` are written beside the reference ones, in
``scenarios/robustness/``; ``stewart-fmu robustness`` runs them all as one sweep and writes the
table and figures (:mod:`stewart_fmu.studies.robustness_report`).

The controllers (:data:`ROBUST_CONTROLLERS`) are the NMPC with its defaults, the PID and the
NMPC as the paper has it (the bias of eqs. 13-14, no estimator, no delay search). For a fair
comparison, the PID of every case saturates at the NMPC's force bound with its anti-windup (the
reference PID scenarios are the paper's, unsaturated). Nothing about the step order or the delay
is bound: the NMPC finds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stewart_fmu.controllers import CONTROLLERS, ControllerKind
from stewart_fmu.names import CONTROLLER, DISTURBANCE, PLATFORM, SENSORS
from stewart_fmu.studies.catalogue import LoopSpec, system_xml, write_ssds
from stewart_fmu.trajectories import TRAJECTORIES

if TYPE_CHECKING:
    from stewart_fmu.sweep.spec import Run

FOLDER = "robustness"
"""The robustness scenarios' folder within the scenarios folder."""
PUSH_START_S = 5.0
"""When the step force of the ``push`` case starts (s)."""


@dataclass(frozen=True)
class RobustnessCase:
    """One way off the nominal case.

    Attributes
    ----------
    name : str
        Its part of the scenario names.
    title : str
        What it is, for tables and figures.
    parameters : dict
        Parameter bindings per component (``platform``, ``disturbance``, ``sensors``).
    legs_only : bool
        The controller measures the leg lengths and rates only.
    algorithm : str or None
        The step order it is run in (``jacobi``), None for the master's default (Gauss-Seidel).
    controller_parameters : dict
        Bindings per controller name (``nmpc``, ``pid``).

    """

    name: str
    title: str
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    legs_only: bool = False
    algorithm: str | None = None
    controller_parameters: dict[str, dict[str, Any]] = field(default_factory=dict)

    def loop(self, trajectory: str, controller: str) -> LoopSpec:
        """The closed loop of this case for one trajectory and controller (of :data:`ROBUST_CONTROLLERS`)."""
        variant = ROBUST_CONTROLLERS[controller]
        parameters = {component: dict(values) for component, values in self.parameters.items()}
        bound = {**variant.bindings, **self.controller_parameters.get(controller, {})}
        if bound:
            parameters[CONTROLLER] = bound
        return LoopSpec(
            trajectory,
            variant.controller,
            parameters=parameters,
            disturbance=DISTURBANCE in parameters,
            sensors=SENSORS in parameters,
            legs_only=self.legs_only,
        )


@dataclass(frozen=True)
class RobustController:
    """A controller of the study: a controller FMU (:data:`CONTROLLERS`) with bindings of its own."""

    controller: str
    label: str
    bindings: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> ControllerKind:
        """Its controller FMU's row of the controller table."""
        return CONTROLLERS[self.controller]


ROBUST_CONTROLLERS: dict[str, RobustController] = {
    "nmpc": RobustController("nmpc", "NMPC"),
    "pid": RobustController("pid", "PID", {"saturate": True, "F_limit": 20.0}),
    "paper": RobustController("nmpc", "NMPC as in the paper", {"offset_free": False, "bias_correction": True}),
}
"""The study's controllers by the last part of their scenario names: the NMPC with its defaults,
the PID saturated at the NMPC's 20 N (with anti-windup), and the paper's NMPC (the bias of
eqs. 13-14 instead of the Kalman filter)."""
PAYLOAD = {
    "m_platform": 1.95,
    "c_prismatic": 2.0,
    "f_coulomb_prismatic": 0.4,
    "tau_coulomb_universal": 0.01,
    "tau_coulomb_spherical": 0.01,
}
"""30 % more platform mass and every friction doubled (the plant's parameters)."""
ENCODER_NOISE = {"noise_leg": 1e-5, "leg_rates_from_lengths": True, "seed": 1}
"""10 um of white noise on the leg lengths, the rates their differences (the Sensors' parameters)."""
PUSH = {"profile": 1, "amplitude_Fx": 5.0, "start_time": PUSH_START_S}
"""A 5 N step force along x (the Disturbance's parameters)."""

CASES: dict[str, RobustnessCase] = {
    case.name: case
    for case in (
        RobustnessCase("payload", "payload +30 % mass, friction x2", {PLATFORM: PAYLOAD}),
        RobustnessCase("push", f"5 N step push along x at {PUSH_START_S:g} s", {DISTURBANCE: PUSH}),
        RobustnessCase(
            "sine",
            "3 N sine force along x and y at 1 Hz",
            {
                DISTURBANCE: {
                    "profile": 2,
                    "amplitude_Fx": 3.0,
                    "amplitude_Fy": 3.0,
                    "frequency": 1.0,
                    "start_time": 1.0,
                }
            },
        ),
        RobustnessCase("noise", "10 um leg-encoder noise, legs only", {SENSORS: ENCODER_NOISE}, legs_only=True),
        RobustnessCase("legs", "leg encoders only", legs_only=True),
        RobustnessCase("jacobi", "Jacobi step order", algorithm="jacobi"),
        RobustnessCase("delay2", "measurement delay 2 samples", {SENSORS: {"delay_samples": 2}}),
        RobustnessCase(
            "combined",
            "payload, encoder noise, Jacobi order and the push",
            {PLATFORM: PAYLOAD, SENSORS: ENCODER_NOISE, DISTURBANCE: PUSH},
            legs_only=True,
            algorithm="jacobi",
        ),
    )
}


def robustness_names() -> list[str]:
    """Every robustness scenario: each trajectory, case and controller."""
    return [
        f"{trajectory}_{case}_{controller}"
        for trajectory in TRAJECTORIES
        for case in CASES
        for controller in ROBUST_CONTROLLERS
    ]


def robust_run_cost(run: Run) -> float:
    """A run's expected wall time against an NMPC run's: a PID run's is about a fifth (docs/benchmarks.md)."""
    controller = ROBUST_CONTROLLERS[split_name(Path(run.scenario).name)[2]].controller
    return 0.2 if controller == "pid" else 1.0


def split_name(name: str) -> tuple[str, str, str]:
    """``(trajectory, case, controller)`` of a robustness scenario's name."""
    rest, controller = name.rsplit("_", 1)
    trajectory, case = rest.rsplit("_", 1)
    return trajectory, case, controller


def robustness_xml(name: str, fmu_folder: str = "../../../fmus", stop_time: float = 20.0) -> str:
    """The ``SystemStructure.ssd`` text of robustness scenario ``name``."""
    trajectory, case_name, controller = split_name(name)
    case = CASES[case_name]
    return system_xml(name, [case.loop(trajectory, controller)], fmu_folder, stop_time, case.algorithm)


def write_robustness_scenarios(scenarios: Path, fmus: Path | None = None) -> list[Path]:
    """Write every robustness scenario into ``scenarios/robustness/<name>/``.

    Parameters
    ----------
    scenarios : Path
        The scenarios' folder.
    fmus : Path, optional
        Where their FMUs are (default: ``fmus`` beside ``scenarios``).

    """
    fmus = Path(scenarios).resolve().parent / "fmus" if fmus is None else fmus
    return write_ssds(scenarios / FOLDER, robustness_names(), robustness_xml, fmus)
