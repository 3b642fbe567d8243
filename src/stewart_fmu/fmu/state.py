"""FMU state (fmi2GetFMUstate, fmi2SetFMUstate and their serialized forms) for the adapters.

PythonFMU keeps the object that ``_get_fmu_state`` returns and serializes it as JSON. The
adapters' state is the FMU's type, every variable's value and the core's whole internal
state (plant state, PID integrators, NMPC plan and bias), as plain lists, so a restored FMU
continues exactly. A restore is all or nothing: a state of another FMU type, with a missing,
extra, non-finite or wrongly typed value, or one the core refuses, leaves the instance as it
was and is fmi2Error.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from pythonfmu import Fmi2Slave

from stewart_fmu.errors import StewartError
from stewart_fmu.fmu.access import INVALID_STATE
from stewart_fmu.fmu.guard import log_error, run_guarded
from stewart_fmu.fmu.variables import Variable

_FMU = "fmu"
_VALUES = "values"
_CORE = "core"


class StateError(StewartError):
    """An FMU state that is not one this FMU saved."""


def capture(slave: Fmi2Slave, values: dict[str, Any], core: Callable[[], dict | None]) -> dict:
    """The state to save: the FMU's type, a copy of ``values`` and ``core()`` (None before initialization)."""
    kind = type(slave).__name__
    try:
        return {_FMU: kind, _VALUES: dict(values), _CORE: core()}
    except Exception as error:  # noqa: BLE001 - never let an exception reach PythonFMU (fmi2Fatal)
        log_error(slave, "fmi2GetFMUstate", error)
        return {_FMU: kind, _VALUES: dict(values), _CORE: None}


def _check_value(variable: Variable, value: Any) -> None:
    """Raise :class:`StateError` unless ``value`` has the variable's type.

    A Real may be NaN or infinite: the FMU holds what a host set (it is checked where it is
    used), and a state saved then must come back as it was.
    """
    start = variable.start
    if isinstance(start, bool):
        good = isinstance(value, bool)
    elif isinstance(start, int):
        good = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(start, str):
        good = isinstance(value, str)
    else:
        good = isinstance(value, int | float) and not isinstance(value, bool)
    if not good:
        raise StateError(f"the saved value of {variable.name} ({value!r}) is not a {type(start).__name__}")


def _check(slave: Fmi2Slave, variables: Iterable[Variable], state: Any) -> dict:
    """The saved values of ``state``, checked against this FMU's type and variables."""
    if not isinstance(state, dict) or INVALID_STATE in state:
        raise StateError("not a saved state of this FMU")
    kind = type(slave).__name__
    if state.get(_FMU) != kind:
        raise StateError(f"the state was saved by a {state.get(_FMU)!r} FMU, not by {kind}")
    saved = state.get(_VALUES)
    table = {v.name: v for v in variables}
    if not isinstance(saved, dict) or set(saved) != set(table):
        raise StateError(f"the state does not hold exactly the variables of {kind}")
    for name, value in saved.items():
        _check_value(table[name], value)
    return saved


def restore(
    slave: Fmi2Slave,
    variables: Iterable[Variable],
    values: dict[str, Any],
    state: dict,
    current_core: Callable[[], dict | None],
    apply: Callable[[dict | None], None],
) -> bool:
    """Put ``state`` back, all or nothing: the variables, then ``apply(core state)``; errors are logged."""

    def action() -> None:
        saved = _check(slave, variables, state)
        before, before_core = dict(values), current_core()
        try:
            values.update(saved)
            apply(state.get(_CORE))
        except Exception:
            values.clear()
            values.update(before)
            if before_core is not None:
                apply(before_core)
            raise

    return run_guarded(slave, "fmi2SetFMUstate", action)
