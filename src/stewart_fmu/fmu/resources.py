"""Compiled libraries shipped in an FMU's ``resources`` folder, with a logged fallback."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

Loaded = TypeVar("Loaded")


def load_resource_library(slave: Fmi2Slave, file_name: str, loader: Callable[[str], Loaded]) -> Loaded | None:
    """Load ``resources/<file_name>`` with ``loader``, or log a warning and return None.

    The caller then runs the uncompiled CasADi functions: slower, same numbers.
    """
    library = Path(slave.resources or ".") / file_name
    if not library.exists():
        slave.log(f"{library} not in the FMU: running uncompiled (slower)", Fmi2Status.warning)
        return None
    try:
        return loader(str(library))
    except RuntimeError as error:
        slave.log(f"cannot load {library} ({error}); running uncompiled (slower)", Fmi2Status.warning)
        return None
