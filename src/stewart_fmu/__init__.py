"""stewart-fmu: FMI co-simulation components for a six-degree-of-freedom Stewart platform.

The physics lives in :mod:`stewart_fmu.model` (free of FMI); :mod:`stewart_fmu.fmu` holds the
thin PythonFMU adapters and their build.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from stewart_fmu.errors import KinematicsError, ParameterError, StewartError, StrokeError

if TYPE_CHECKING:
    from stewart_fmu.model.parameters import PlatformParameters
    from stewart_fmu.model.plant import Plant
    from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel

_MODEL_NAMES = {
    "HOME_POSE": "stewart_fmu.model.platform",
    "Plant": "stewart_fmu.model.plant",
    "PlatformParameters": "stewart_fmu.model.parameters",
    "StewartPlatformModel": "stewart_fmu.model.platform",
}
"""The model's names, imported when first asked for: a command that runs FMUs needs no CasADi."""


def __getattr__(name: str) -> Any:
    if name in _MODEL_NAMES:
        return getattr(importlib.import_module(_MODEL_NAMES[name]), name)
    raise AttributeError(f"module 'stewart_fmu' has no attribute {name!r}")


__all__ = [
    "HOME_POSE",
    "KinematicsError",
    "ParameterError",
    "Plant",
    "PlatformParameters",
    "StewartError",
    "StewartPlatformModel",
    "StrokeError",
]
