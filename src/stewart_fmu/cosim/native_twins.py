"""``--native``: every component whose FMU has a native twin runs the twin, found beside the FMU.

A twin has the same variables, so the scenario's connections and bindings stay as they are;
a component without a twin keeps its PythonFMU FMU (and a note says so).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from stewart_fmu.cosim.ssp import Scenario, ScenarioError
from stewart_fmu.names import NATIVE_SUFFIX, NATIVE_TWINS


def native_twin(source: Path) -> Path | None:
    """The native twin's file of the FMU ``source`` (``<stem>Native.fmu`` beside it); None when it has none."""
    if source.stem not in NATIVE_TWINS:
        return None
    return source.with_name(f"{source.stem}{NATIVE_SUFFIX}{source.suffix}")


def use_native_twins(scenario: Scenario, keep: Iterable[str] = ()) -> list[str]:
    """Run every component of ``scenario`` but those in ``keep`` (swapped already) on its native twin.

    Returns a note for each component that has no twin (it keeps its FMU).

    Raises
    ------
    ScenarioError
        A twin is not built beside its PythonFMU FMU.

    """
    kept, notes = set(keep), []
    for component in scenario.components:
        if component.name in kept or component.source.stem.removesuffix("3").endswith(NATIVE_SUFFIX):
            continue
        twin = native_twin(component.source)
        if twin is None:
            notes.append(f"--native: {component.name} ({component.source.name}) has no native twin; it runs as it is")
        elif not twin.is_file():
            raise ScenarioError(
                f"--native: {twin} is not built; build the native twins with `make fmus` "
                f"(stewart-fmu build-fmus --out {component.source.parent})"
            )
        else:
            component.source = twin
    return notes
