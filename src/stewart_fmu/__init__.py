"""stewart-fmu: FMI co-simulation components for a six-degree-of-freedom Stewart platform.

The physics lives in :mod:`stewart_fmu.model` (free of FMI); :mod:`stewart_fmu.fmu` holds the
thin PythonFMU adapters and their build.
"""

from stewart_fmu.errors import KinematicsError, ParameterError, StewartError, StrokeError
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel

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
