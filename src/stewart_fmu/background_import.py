"""Modules imported on a thread while the main thread waits on FMUs (their C calls release the GIL).

A run's figures need matplotlib and its report plotly, half a second of imports that a native
loop's run can hide: most of a run is spent inside the FMUs' C, where the main thread holds
no GIL. While the importing thread lives, the interpreter's switch interval is shortened, so
that the main thread, back from each C call, gets the GIL within a tenth of a millisecond
instead of after the default 5 ms (which would stall the loop for as long as the imports run).
"""

from __future__ import annotations

import importlib
import sys
import threading

SWITCH_INTERVAL_S = 1e-4
"""The switch interval while the imports run (s); the interpreter's own is restored after."""


class BackgroundImport:
    """Import ``modules`` on a thread within a ``with`` block; the block's end waits for them.

    An import that fails on the thread is left to fail again, with its own traceback, where
    the caller imports the module itself.
    """

    def __init__(self, *modules: str) -> None:
        self.modules = modules
        self._thread = threading.Thread(target=self._import, name="background-import", daemon=True)
        self._interval = sys.getswitchinterval()

    def _import(self) -> None:
        for name in self.modules:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001, S112 - raised again where the module is imported for use
                continue

    def __enter__(self) -> BackgroundImport:
        if not all(name in sys.modules for name in self.modules):
            sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._thread.ident is not None:  # (started)
            self._thread.join()
        sys.setswitchinterval(self._interval)
