"""SIGINT and SIGTERM held while a command works, and acted on where its work can stop cleanly.

Python raises ``KeyboardInterrupt`` wherever the main thread is when SIGINT arrives. Inside FMU
code PythonFMU destroys the instance; inside an import, a C extension's initialisation turns it
into an ``ImportError``, which a library's optional import then swallows: the interrupt is lost
and the command goes on (an `animate` interrupted while it loaded its libraries kept rendering
its frames). So while :class:`HeldSignals` is active the signals are only noted, and the work
checks :attr:`HeldSignals.received` between its steps or frames.
"""

from __future__ import annotations

import signal
import threading


class HeldSignals:
    """While active (in the main thread), SIGINT and SIGTERM only set :attr:`received` (the first one's number)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received = 0
        self._previous: dict[int, object] = {}

    def _note(self, number: int, frame: object) -> None:
        self.received = self.received or number

    def __enter__(self) -> HeldSignals:
        if threading.current_thread() is threading.main_thread():
            for number in self.SIGNALS:
                self._previous[number] = signal.signal(number, self._note)
        return self

    def __exit__(self, *exc: object) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
