"""Checked get and set of FMU variables, and FMU-state bytes, for the adapters (FMI 2.0 semantics).

PythonFMU 0.7.0 raises on an unknown value reference, a get or set of the wrong type and
state bytes it cannot parse; the exception becomes fmi2Fatal and the next call on that
instance crashes the host. Here each of those is a logged fmi2Error (the status shim returns
it to the host) and the instance stays usable. A set is all or nothing: every value
reference, type and value is checked before any is written. FMI 2.0 also forbids setting an
output, and a fixed parameter once initialization is over.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

from stewart_fmu.errors import FMI_INTEGER_RANGE, StewartError
from stewart_fmu.fmu.guard import log_error
from stewart_fmu.fmu.lifecycle import Lifecycle, Phase

INVALID_STATE = "invalid_state"
"""Key of what :meth:`CheckedAccess._fmu_state_from_bytes` returns for bytes it cannot read."""


class VariableAccessError(StewartError):
    """An FMI get or set that names an unknown variable, the wrong type, or a variable it may not set."""


def _value_error(kind: type, value: object) -> str | None:
    """Why ``value`` is not a value of the FMI type ``kind`` (None when it is)."""
    if kind is Real:
        number = isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool))
        return None if number else "a Real"
    if kind is Integer:
        if isinstance(value, bool) or not isinstance(value, int):
            return "an Integer"
        low, high = FMI_INTEGER_RANGE
        return None if low <= value <= high else f"an Integer in [{low}, {high}]"
    if kind is Boolean:
        return None if isinstance(value, bool) or value in (0, 1) else "a Boolean"
    return None if isinstance(value, str) else "a String"


class CheckedAccess(Fmi2Slave):
    """Fmi2Slave with FMI 2.0's error semantics for variable access and state bytes.

    Attributes
    ----------
    lifecycle : Lifecycle
        The instance's phase and clock: a get or set in a phase that does not allow it is
        refused (fmi2Error), as any other call the adapter checks.

    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.lifecycle = Lifecycle()

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """PythonFMU's ``modelDescription.xml``, with the start values read as at initialization.

        PythonFMU's builder reads them through :meth:`get_real` and the others before any
        initialization, where FMI 2.0 allows no get (and a host gets fmi2Error).
        """
        phase, self.lifecycle.phase = self.lifecycle.phase, Phase.INITIALIZATION
        try:
            return super().to_xml({} if model_options is None else model_options)
        finally:
            self.lifecycle.phase = phase

    def _stepping(self) -> bool:
        """Whether initialization is over (fixed parameters may no longer be set)."""
        return self.lifecycle.phase in (Phase.STEPPING, Phase.TERMINATED)

    def _variable(self, call: str, reference: int, kind: type) -> Any:
        variable = self.vars.get(reference)
        if variable is None:
            known = sorted(self.vars)
            raise VariableAccessError(
                f"value reference {reference} is unknown; allowed: {known[0]} .. {known[-1]}"
                if known
                else f"value reference {reference} is unknown; the FMU has no variables"
            )
        if not isinstance(variable, kind):
            raise VariableAccessError(
                f"{variable.name} (value reference {reference}) is a {type(variable).__name__}, not a {kind.__name__}"
            )
        return variable

    def _get(self, call: str, kind: type, references: Sequence[int], convert: Callable[[Any], Any]) -> list:
        try:
            self.lifecycle.check(call)
            return [convert(self._variable(call, r, kind).getter()) for r in references]
        except Exception as error:  # noqa: BLE001 - any escape would be fmi2Fatal and kill the instance
            log_error(self, call, error)
            return [convert(False if kind is Boolean else "" if kind is String else 0)] * len(references)

    def _set(self, call: str, kind: type, references: Sequence[int], values: Sequence[Any]) -> None:
        try:
            self.lifecycle.check(call)
            checked = []
            for reference, value in zip(references, values, strict=True):
                variable = self._variable(call, reference, kind)
                if variable.causality == Fmi2Causality.output:
                    raise VariableAccessError(f"{variable.name} is an output; a host may not set it")
                if (
                    variable.causality == Fmi2Causality.parameter
                    and variable.variability == Fmi2Variability.fixed
                    and self._stepping()
                ):
                    raise VariableAccessError(
                        f"{variable.name} is a fixed parameter; set it before fmi2ExitInitializationMode"
                    )
                wanted = _value_error(kind, value)
                if wanted is not None:
                    raise VariableAccessError(f"{variable.name} = {value!r} is not {wanted}")
                checked.append((variable, value))
        except Exception as error:  # noqa: BLE001 - any escape would be fmi2Fatal and kill the instance
            log_error(self, call, error)
            return
        for variable, value in checked:
            variable.setter(value)

    def get_real(self, vrs: list[int]) -> list[float]:
        """fmi2GetReal, checked."""
        return self._get("fmi2GetReal", Real, vrs, float)

    def get_integer(self, vrs: list[int]) -> list[int]:
        """fmi2GetInteger, checked."""
        return self._get("fmi2GetInteger", Integer, vrs, int)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """fmi2GetBoolean, checked."""
        return self._get("fmi2GetBoolean", Boolean, vrs, bool)

    def get_string(self, vrs: list[int]) -> list[str]:
        """fmi2GetString, checked."""
        return self._get("fmi2GetString", String, vrs, str)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """fmi2SetReal, checked, all or nothing."""
        self._set("fmi2SetReal", Real, vrs, values)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """fmi2SetInteger, checked, all or nothing."""
        self._set("fmi2SetInteger", Integer, vrs, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """fmi2SetBoolean, checked, all or nothing."""
        self._set("fmi2SetBoolean", Boolean, vrs, values)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """fmi2SetString, checked, all or nothing."""
        self._set("fmi2SetString", String, vrs, values)

    # PythonFMU calls these two on the class, not the instance: they cannot log. A failure is
    # a state holding only INVALID_STATE, which the status shim recognises (it re-serializes
    # every deserialized state and checks that it starts with this FMU's type) and reports as
    # fmi2Error; fmi2SetFMUstate refuses it too.
    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as error:  # noqa: BLE001 - any escape would be fmi2Fatal and kill the instance
            return json.dumps({INVALID_STATE: f"cannot serialize: {type(error).__name__}: {error}"}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict:
        """The state in ``state``, or ``{INVALID_STATE: why}`` when the bytes are not one."""
        try:
            data = json.loads(bytes(state).decode("utf-8"))
            if not isinstance(data, dict):
                return {INVALID_STATE: "not a saved FMU state (no JSON object)"}
            return data
        except (ValueError, RecursionError, UnicodeDecodeError, MemoryError) as error:
            why = str(error).splitlines()[0][:200] if str(error) else type(error).__name__
            return {INVALID_STATE: f"not a saved FMU state ({type(error).__name__}: {why})"}
