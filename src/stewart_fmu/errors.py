"""Exceptions raised by the Stewart platform core.

Every exception carries a message that names the variable, the value and the allowed range,
so that a command line or an FMU can pass it on to a person unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class StewartError(Exception):
    """Base class of all errors raised by :mod:`stewart_fmu`."""


class ParameterError(StewartError, ValueError):
    """A parameter or an input value is outside its allowed range, or not finite."""


class ResultsError(StewartError):
    """A results file that cannot be read or lacks a column that a plot or metric needs."""


class StrokeError(StewartError):
    """A leg length is outside the actuator stroke ``[L_min, L_max]``."""


class KinematicsError(StewartError):
    """Forward kinematics did not converge, or a pose cannot be reached."""


class IntegrationError(StewartError):
    """The plant state became non-finite while integrating a step."""


def check_finite(names: str | Sequence[str], values: object) -> np.ndarray:
    """Raise :class:`ParameterError` if any entry of ``values`` is NaN or infinite; else return them.

    Parameters
    ----------
    names : str or sequence of str
        Name of the variable (entries are then called ``name[i]``), or one name per entry
        (for example ``["F1", ..., "F6"]``), used in the message.
    values : array_like
        Scalar or array to check.

    Returns
    -------
    numpy.ndarray
        The values as a flat float array.

    """
    array = np.atleast_1d(np.asarray(values, dtype=float))
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        index = int(bad[0])
        if isinstance(names, str):
            label = names if array.size == 1 else f"{names}[{index}]"
        else:
            label = names[index]
        raise ParameterError(f"{label} = {array[index]} is not finite; allowed: a finite real number")
    return array.ravel()


FMI_INTEGER_RANGE = (-(2**31), 2**31 - 1)
"""The values an FMI 2.0 Integer (``fmi2Integer``, 32 bits) can hold."""

MAX_STEP_SIZE_S = 1.0
"""Largest communication step the FMUs accept (s): 100 samples of the controllers, 400 plant substeps."""


def check_step_size(step_size: float) -> float:
    """Raise :class:`ParameterError` unless ``step_size`` (s) is in ``(0, MAX_STEP_SIZE_S]``; return it."""
    value = float(step_size)
    if not (np.isfinite(value) and 0 < value <= MAX_STEP_SIZE_S):
        raise ParameterError(
            f"step size = {value:.4g} s is out of range; allowed: greater than 0 and at most {MAX_STEP_SIZE_S:g} s"
        )
    return value
