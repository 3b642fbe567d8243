"""Log messages without the memory PythonFMU 0.7.0's library keeps of each.

After every FMI call the library reads each queued message's ``msg``, ``category`` and ``status``
with ``PyObject_GetAttr`` and never releases those references, so every message text an adapter
logged stayed in memory for good (466 bytes per refused step of the PID). A message's category
is therefore always an interned string (one object for every message of a status, whose leaked
references cost nothing), and its text a copy of its own: once the library has taken the message
from the queue, the reference it kept is released here, when it is the only one left besides the
message's own (a library that releases its references is left alone).
"""

from __future__ import annotations

import ctypes
import sys
from typing import Any

_REFERENCES_LEFT_BY_THE_LIBRARY = 4
"""The text's references once the library has read it: the message's attribute, the name that
reads it, ``sys.getrefcount``'s argument, and the library's."""


def interned_category(status_name: str, categories: dict[str, str]) -> str:
    """The category PythonFMU gives a message of ``status_name`` ("logStatusError", or "logAll"), interned."""
    category = f"logStatus{status_name.capitalize()}"
    return sys.intern(category if category in categories else "logAll")


def private_text(text: str) -> str:
    """A copy of ``text`` that no one else holds (the empty string stays the shared one, never released)."""
    return "".join(("", text))


class LoggedMessages:
    """The messages an FMU instance handed to PythonFMU's queue that the library may still hold.

    Parameters
    ----------
    queue : list
        The instance's log queue (``Fmi2Slave.log_queue``), which the library empties after each call.

    """

    def __init__(self, queue: list[Any]) -> None:
        self._queue = queue
        self._handed: list[Any] = []

    def handed(self, message: Any) -> None:
        """``message`` (a ``LogMsg`` with a :func:`private_text`) went onto the queue."""
        self._handed.append(message)

    def release(self) -> None:
        """Release the library's reference to the text of every message it has taken from the queue."""
        waiting = []
        for message in self._handed:
            if any(queued is message for queued in self._queue):
                waiting.append(message)  # not read yet
                continue
            text = message.msg
            if sys.getrefcount(text) == _REFERENCES_LEFT_BY_THE_LIBRARY:
                ctypes.pythonapi.Py_DecRef(ctypes.py_object(text))
        self._handed = waiting
