"""The controller FMUs, each described once: what the scenarios wire, record and bind, and how it is built.

The scenario catalogue (:mod:`stewart_fmu.studies.catalogue`), the metrics, the plots, the
command line and the FMU build all read :data:`CONTROLLERS`. A new controller FMU is its core,
its adapter and one row here.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from stewart_fmu.names import (
    DISTURBANCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)

PID_SCENARIO_KD = 25.0
"""Derivative gain (N s/m) that the PID scenarios bind.

The paper's kd = 10 N s/m leaves the PID unstable on this plant: with kp = 200 and ki = 800,
the Routh criterion kd kp > m ki needs kd > 14.3 N s/m for the heaviest leg-space mode
(3.57 kg, tilt). Jacobi order's extra step of delay destabilises large kd; 25 keeps all four
trajectories inside the stroke for 20 s in both orders (docs/design.md).
"""


@dataclass(frozen=True)
class ControllerKind:
    """One controller FMU as the scenarios and the tools see it.

    Attributes
    ----------
    name : str
        Short name, the suffix of its scenarios (``circle_<name>``).
    label : str
        Name in tables and plot legends.
    model_identifier : str
        FMU model identifier and file stem (``fmus/<model_identifier>.fmu``).
    adapter : str
        Module of its PythonFMU adapter in :mod:`stewart_fmu.fmu`.
    references : tuple of str
        Trajectory outputs it reads (same names on both sides).
    measured : tuple of str
        Plant outputs it reads (same names on both sides).
    recorded : tuple of (str, str)
        Outputs recorded although not wired: (name, SSP type).
    bindings : dict
        Parameter values its reference scenarios bind.
    leg_encoder_bindings : dict
        What it binds to read the leg lengths and rates only (when its ``measured`` are not those).
    sensor_bindings : tuple of str
        The Sensors FMU's parameters it has too (what it assumes of its measurement): a scenario
        with the Sensors binds the same values to both.
    delay_parameter : str or None
        Its parameter that fixes the loop delay in samples (0 for Gauss-Seidel, 1 for Jacobi,
        more with a sensor's delay; -1, its default, finds it); None where it has none.
    delay_found, delay_in_use : str or None
        Its outputs that give the loop delay the run's data show and the one it predicts with
        (samples).
    feedback_time, preparation_time, status : str or None
        Its outputs that give the wall time of a step's feedback and preparation (s) and a
        solver status (0 solved); None where it has none.

    """

    name: str
    label: str
    model_identifier: str
    adapter: str
    references: tuple[str, ...]
    measured: tuple[str, ...]
    recorded: tuple[tuple[str, str], ...] = ()
    bindings: dict[str, Any] = field(default_factory=dict)
    leg_encoder_bindings: dict[str, Any] = field(default_factory=dict)
    sensor_bindings: tuple[str, ...] = ()
    delay_parameter: str | None = None
    delay_found: str | None = None
    delay_in_use: str | None = None
    feedback_time: str | None = None
    preparation_time: str | None = None
    status: str | None = None

    @property
    def wall_times(self) -> tuple[str, ...]:
        """Its outputs that are wall times, not results (no two runs agree on them)."""
        return tuple(name for name in (self.feedback_time, self.preparation_time) if name)


CONTROLLERS: dict[str, ControllerKind] = {
    kind.name: kind
    for kind in (
        ControllerKind(
            name="nmpc",
            label="NMPC",
            model_identifier="NMPC",
            adapter="nmpc_fmu",
            references=REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES,
            measured=POSE_NAMES + RATE_NAMES,
            recorded=(
                ("solve_time", "Real"),
                ("preparation_time", "Real"),
                ("status", "Integer"),
                *((name, "Real") for name in DISTURBANCE_NAMES),
                ("loop_delay", "Integer"),
                ("loop_delay_found", "Integer"),
                ("reference_lead", "Integer"),
            ),
            leg_encoder_bindings={"legs_only": True},
            sensor_bindings=(
                "noise_position",
                "noise_angle",
                "noise_velocity",
                "noise_angular_rate",
                "noise_leg",
                "noise_leg_rate",
                "leg_rates_from_lengths",
            ),
            delay_parameter="input_delay",
            delay_found="loop_delay_found",
            delay_in_use="loop_delay",
            feedback_time="solve_time",
            preparation_time="preparation_time",
            status="status",
        ),
        ControllerKind(
            name="pid",
            label="PID",
            model_identifier="PID",
            adapter="pid_fmu",
            references=REFERENCE_POSE_NAMES,
            measured=LEG_NAMES + LEG_RATE_NAMES,
            bindings={"kd": PID_SCENARIO_KD},
        ),
    )
}


def controller_for_fmu(model_identifier: str) -> ControllerKind | None:
    """The controller whose FMU has this model identifier (file stem), or None."""
    return next((kind for kind in CONTROLLERS.values() if kind.model_identifier == model_identifier), None)


DELAY_EVIDENCE_ROWS = 50
"""Last rows of a run in which the delay found must hold for a warning about a fixed setting."""


def delay_warnings(frame: pd.DataFrame, components: Iterable[tuple[str, str, dict[str, Any]]]) -> list[str]:
    """Where a controller's fixed delay setting disagrees with the delay its run found.

    ``components`` are ``(name, FMU model identifier, bound parameters)``; ``frame`` is the
    run's results, with the controllers' recorded ``delay_found`` outputs.
    """
    warnings = []
    for name, model_identifier, parameters in components:
        kind = controller_for_fmu(model_identifier)
        if kind is None or kind.delay_parameter is None or kind.delay_found is None:
            continue
        fixed = int(parameters.get(kind.delay_parameter, -1))
        column = f"{name}.{kind.delay_found}"
        if fixed < 0 or column not in frame or len(frame) <= DELAY_EVIDENCE_ROWS:
            continue
        found = frame[column].to_numpy()[-DELAY_EVIDENCE_ROWS:]
        if np.all(found == found[0]) and int(found[0]) != fixed:
            delay = int(found[0])
            warnings.append(
                f"{name}: {kind.delay_parameter} = {fixed} but the run shows a loop delay of {delay} "
                f"sample{'s' if delay != 1 else ''}: the {kind.label} predicts its forces acting at the wrong "
                f"time and tracks worse; bind {kind.delay_parameter} = {delay}, or -1 to follow the delay found"
            )
    return warnings


def timed_controller(columns: Iterable[str], component: str = "controller") -> ControllerKind | None:
    """The controller whose feedback-time output ``<component>.<name>`` is among ``columns`` (a results table's)."""
    present = set(columns)
    return next(
        (k for k in CONTROLLERS.values() if k.feedback_time and f"{component}.{k.feedback_time}" in present), None
    )
