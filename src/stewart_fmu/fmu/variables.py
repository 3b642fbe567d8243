"""Declarations of FMU variables: each variable is written once, in a table of :class:`Variable`.

The adapters register their variables from such a table, and the build reads the same table
to add units to ``modelDescription.xml`` (PythonFMU 0.7.0 writes none).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

from stewart_fmu.model.parameters import PlatformParameters


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Attributes
    ----------
    name : str
        FMI name (part of the contract: scenarios wire by it).
    causality : str
        ``"input"``, ``"output"`` or ``"parameter"``.
    start : float, bool or str
        Start value; its Python type selects the FMI type (Real, Integer, Boolean, String).
    unit : str
        Unit (``""`` for none).
    description : str
        Text for ``modelDescription.xml``.
    tunable : bool
        For parameters: may change between steps (``tunable``) or only before
        initialization (``fixed``).
    low, high : float or None
        The allowed range, written as ``min`` and ``max`` (None: unbounded on that side).

    """

    name: str
    causality: str
    start: Any
    unit: str
    description: str
    tunable: bool = False
    low: float | None = None
    high: float | None = None


def register_variables(
    slave: Fmi2Slave,
    variables: Iterable[Variable],
    values: dict[str, Any],
    before_output: Callable[[], None] | None = None,
) -> None:
    """Register every variable on ``slave``, stored in ``values`` under its name.

    ``values`` receives each start value; getters and setters read and write it there, so a
    setter never raises (PythonFMU would turn an exception into fmi2Fatal): values are checked
    where they are used. ``before_output``, when given, runs before an output is read (an
    adapter computes its initial outputs there while in initialization mode). A bound method is
    held weakly: a getter that kept its FMU instance alive would make a reference cycle, freed
    only by the garbage collector in ``Py_Finalize``, where freeing CasADi objects crashes.
    """
    hook = None
    if before_output is not None:
        hook = weakref.WeakMethod(before_output) if hasattr(before_output, "__self__") else lambda: before_output

    def output_getter(name: str) -> Callable[[], Any]:
        def get() -> Any:
            method = hook()
            if method is not None:
                method()
            return values[name]

        return get

    for variable in variables:
        values[variable.name] = variable.start
        kind = {bool: Boolean, int: Integer, str: String}.get(type(variable.start), Real)
        extra: dict[str, Any] = {}
        if variable.causality == "parameter":
            extra["variability"] = Fmi2Variability.tunable if variable.tunable else Fmi2Variability.fixed
        elif kind is not Real:
            extra["variability"] = Fmi2Variability.discrete  # FMI 2.0: only Reals may be continuous
        slave.register_variable(
            kind(
                variable.name,
                causality=getattr(Fmi2Causality, variable.causality),
                description=variable.description,
                getter=(
                    output_getter(variable.name)
                    if hook is not None and variable.causality == "output"
                    else (lambda name=variable.name: values[name])
                ),
                setter=lambda value, name=variable.name: values.__setitem__(name, value),
                **extra,
            )
        )


def declared_variables(declared: type, names: Iterable[str] | None = None, tunable: bool = True) -> list[Variable]:
    """Parameters from a dataclass declared with :func:`~stewart_fmu.model.parameters.declare`.

    Parameters
    ----------
    declared : type
        The dataclass (for example :class:`PlatformParameters`); its defaults are the starts.
    names : iterable of str, optional
        Only these fields (all by default).
    tunable : bool
        Whether they may change between steps (validated, and taking effect, at the next
        step), or only before initialization.

    """
    defaults = declared()
    wanted = None if names is None else set(names)
    return [
        Variable(
            spec.name,
            "parameter",
            getattr(defaults, spec.name),
            spec.metadata["unit"],
            spec.metadata["description"],
            tunable=tunable,
            low=_finite(spec.metadata.get("low")),
            high=_finite(spec.metadata.get("high")),
        )
        for spec in dataclasses.fields(declared)
        if wanted is None or spec.name in wanted
    ]


def _finite(bound: float | None) -> float | None:
    return bound if bound is not None and math.isfinite(bound) else None


def platform_parameter_variables(names: Iterable[str] | None = None) -> list[Variable]:
    """The platform's physical parameters, from :class:`PlatformParameters` (tunable)."""
    return declared_variables(PlatformParameters, names)


class DeclaredGroup:
    """The values of one declared dataclass's parameters among an FMU's variables.

    Compares the raw values (cheap, every step) and builds and validates the dataclass only
    when they changed; a rejected change stays rejected (it is checked again next step).
    """

    def __init__(self, declared: type, values: dict[str, Any]) -> None:
        self.declared = declared
        self.values = values
        self.names = [spec.name for spec in dataclasses.fields(declared) if spec.name in values]
        self._accepted: tuple[Any, ...] | None = None

    def _raw(self) -> tuple[Any, ...]:
        return tuple(self.values[name] for name in self.names)

    def changed(self) -> bool:
        """Whether a value differs from the last accepted ones."""
        return self._raw() != self._accepted

    def read(self) -> Any:
        """The dataclass built from the current values (raises ParameterError if invalid)."""
        raw = self._raw()
        instance = self.declared(**dict(zip(self.names, raw, strict=True)))
        self._accepted = raw
        return instance


def group(
    names: Iterable[str],
    causality: str,
    unit: str | Iterable[str],
    template: str,
    starts: Iterable[float] | None = None,
) -> list[Variable]:
    """Variables of one kind: ``template`` is formatted with ``name`` and ``index`` (from 1).

    ``unit`` is one unit for all or one per name; ``starts`` the start values (0 by default).
    """
    names = list(names)
    units = [unit] * len(names) if isinstance(unit, str) else list(unit)
    start_values = [0.0] * len(names) if starts is None else [float(v) for v in starts]
    return [
        Variable(name, causality, start, unit_, template.format(name=name, index=i + 1))
        for i, (name, unit_, start) in enumerate(zip(names, units, start_values, strict=True))
    ]
