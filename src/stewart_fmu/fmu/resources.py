"""Compiled libraries shipped in an FMU's ``resources`` folder, with a logged fallback.

The model's functions (:meth:`StewartModel.all`) are one library, compiled once into the cache
and shipped by every FMU that evaluates the model (the plant and the PID).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.model.compiled import compile_function
from stewart_fmu.model.model import StewartModel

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


MODEL_LIBRARY = "model_functions.so"
"""File name, in an FMU's resources, of the model's compiled functions (built by `make fmus`)."""


def compile_model(cache: Path, model: StewartModel | None = None) -> tuple[Path | None, str]:
    """The functions of ``model`` (by default a new one) as compiled C in ``cache``: the library, or None and why."""
    return compile_function((model or StewartModel()).all(), cache, "stewart_model")


def load_model(slave: Fmi2Slave) -> StewartModel:
    """The model from ``resources/`` (:data:`MODEL_LIBRARY`), else built symbolically (slower, the same numbers)."""
    return load_resource_library(slave, MODEL_LIBRARY, StewartModel.load) or StewartModel()
