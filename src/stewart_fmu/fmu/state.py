"""FMU state (fmi2GetFMUstate, fmi2SetFMUstate and their serialized forms) for the adapters.

PythonFMU keeps the object that ``_get_fmu_state`` returns and serializes it as JSON. The
adapters' state is every variable's value and the core's whole internal state (plant state,
PID integrators, NMPC plan and bias), as plain lists, so a restored FMU continues exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.fmu.guard import run_guarded

_VALUES = "values"
_CORE = "core"


def capture(slave: Fmi2Slave, values: dict[str, Any], core: Callable[[], dict | None]) -> dict:
    """The state to save: a copy of ``values`` and ``core()`` (None before initialization)."""
    try:
        return {_VALUES: dict(values), _CORE: core()}
    except Exception as error:  # noqa: BLE001 - never let an exception reach PythonFMU (fmi2Fatal)
        slave.log(f"fmi2GetFMUstate: unexpected {type(error).__name__}: {error}", Fmi2Status.error)
        return {_VALUES: dict(values), _CORE: None}


def restore(slave: Fmi2Slave, values: dict[str, Any], state: dict, apply: Callable[[dict | None], None]) -> bool:
    """Put ``state`` back: the variables, then ``apply(core state)``; errors are logged."""

    def action() -> None:
        values.update(state[_VALUES])
        apply(state[_CORE])

    return run_guarded(slave, "fmi2SetFMUstate", action)
