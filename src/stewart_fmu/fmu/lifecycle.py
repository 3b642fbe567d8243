"""The FMI 2.0 co-simulation state machine of the PythonFMU FMUs: which call each state allows, and the clock.

As the FMI Reference FMUs check it (their masks), without their error state: a refused call
or a failed step is ``fmi2Error`` and the instance stays where it was, usable. A step must
start where the last one ended (or the experiment's start), within 1e-5 s or a relative
1e-5, and must not pass the stop time the host gave.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from stewart_fmu.errors import StewartError


class Phase(Enum):
    """Where an instance is in its life (FMI 2.0 co-simulation)."""

    INSTANTIATED = "instantiated"
    INITIALIZATION = "in initialization mode"
    STEPPING = "initialized (stepping)"
    TERMINATED = "terminated"


_SETTABLE = frozenset({Phase.INSTANTIATED, Phase.INITIALIZATION, Phase.STEPPING})
_READABLE = frozenset({Phase.INITIALIZATION, Phase.STEPPING, Phase.TERMINATED})
_ANY = frozenset(Phase)
ALLOWED: dict[str, frozenset[Phase]] = {
    "fmi2SetupExperiment": frozenset({Phase.INSTANTIATED}),
    "fmi2EnterInitializationMode": frozenset({Phase.INSTANTIATED}),
    "fmi2ExitInitializationMode": frozenset({Phase.INITIALIZATION}),
    "fmi2DoStep": frozenset({Phase.STEPPING}),
    "fmi2Terminate": frozenset({Phase.STEPPING}),
    **{f"fmi2Get{kind}": _READABLE for kind in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{kind}": _SETTABLE for kind in ("Real", "Integer", "Boolean", "String")},
    "fmi2GetFMUstate": _ANY,
    "fmi2SetFMUstate": _ANY,
}
"""The phases each call may come in (the Reference FMUs' masks for co-simulation)."""

TIME_TOLERANCE = 1e-5
"""How far (s, or relative) a step's start may be from where the last one ended."""


class CallSequenceError(StewartError):
    """An FMI call in a phase that does not allow it, or a step that does not start where the last one ended."""


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= TIME_TOLERANCE or abs(a - b) <= TIME_TOLERANCE * max(abs(a), abs(b))


@dataclass
class Lifecycle:
    """An instance's phase and clock: the next communication point and the stop time (s)."""

    phase: Phase = Phase.INSTANTIATED
    time: float = 0.0
    """Where the next step must start."""
    stop_time: float | None = None

    def check(self, call: str) -> None:
        """Raise :class:`CallSequenceError` when ``call`` may not come now."""
        allowed = ALLOWED[call]
        if self.phase not in allowed:
            where = " or ".join(phase.value for phase in Phase if phase in allowed)
            raise CallSequenceError(
                f"not allowed now: the FMU is {self.phase.value}; {call} is allowed when it is {where}"
            )

    def check_step(self, current_time: float, step_size: float) -> None:
        """Raise :class:`CallSequenceError` for a step that does not start at :attr:`time` or passes the stop time."""
        self.check("fmi2DoStep")
        if not (math.isfinite(current_time) and _close(current_time, self.time)):
            raise CallSequenceError(
                f"currentCommunicationPoint = {current_time!r} s, but the last step ended at {self.time!r} s "
                "(a step starts where the last one ended; fmi2SetFMUstate goes back)"
            )
        end = current_time + step_size
        if self.stop_time is not None and end > self.stop_time and not _close(end, self.stop_time):
            raise CallSequenceError(
                f"a step from {current_time!r} s of {step_size!r} s ends after the stop time {self.stop_time!r} s "
                "given in fmi2SetupExperiment"
            )

    def snapshot(self) -> dict:
        """As plain data, for the FMU state."""
        return {"phase": self.phase.name, "time": self.time, "stop_time": self.stop_time}

    @classmethod
    def from_snapshot(cls, data: object) -> Lifecycle:
        """The lifecycle of a :meth:`snapshot` (ValueError if it is not one)."""
        if not isinstance(data, dict) or set(data) != {"phase", "time", "stop_time"}:
            raise ValueError("no lifecycle")
        stop = data["stop_time"]
        if not isinstance(data["time"], int | float) or not (stop is None or isinstance(stop, int | float)):
            raise ValueError("a lifecycle's times are numbers")
        return cls(Phase[data["phase"]], float(data["time"]), None if stop is None else float(stop))
