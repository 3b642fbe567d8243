"""Error handling shared by the FMU adapters.

PythonFMU 0.7.0 turns an exception that escapes into fmi2Fatal and destroys the Python
instance. The adapters instead run each FMI call through :func:`run_guarded`: an error is
logged with status fmi2Error (the status shim in the FMU's binary then returns fmi2Error to
the host) and the instance stays usable.
"""

from __future__ import annotations

from collections.abc import Callable

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from stewart_fmu.errors import StewartError


def run_guarded(slave: Fmi2Slave, call: str, action: Callable[[], None]) -> bool:
    """Run ``action``; on an error log it with status fmi2Error and return False.

    Parameters
    ----------
    slave : Fmi2Slave
        The FMU instance, whose logger receives the message.
    call : str
        FMI call that is running (for the message), for example ``"fmi2DoStep"``.
    action : callable
        The work to do.

    Returns
    -------
    bool
        True when ``action`` completed.

    """
    try:
        action()
    except Exception as error:  # noqa: BLE001 - any escape would be fmi2Fatal and kill the instance
        log_error(slave, call, error)
        return False
    return True


def log_error(slave: Fmi2Slave, call: str, error: Exception) -> None:
    """Log ``error`` on ``slave`` with status fmi2Error: its message, or its type too when it is not ours (a bug)."""
    message = str(error) if isinstance(error, StewartError) else f"unexpected {type(error).__name__}: {error}"
    slave.log(f"{call}: {message}", Fmi2Status.error)
