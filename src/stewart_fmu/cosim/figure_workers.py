"""A run's figures and report made in two processes beside the command, on both of the machine's cores.

A 20 s run's four PNG figures and its report took about a second of one core after the run,
longer than a native loop's run itself. :class:`FigureWorkers` are processes forked before the
run starts (a fork copies only the thread that calls it, so they are made while the command
has no other thread). While the run runs they import matplotlib and plotly and draw a small
figure each (a process's first figure loads fonts and templates); after it they draw what
they are handed, side by side, while the command waits. The command itself then never
imports matplotlib or plotly, and its run shares no interpreter lock with that work. They are
started once the scenario is read and checked (a command refused for its input forks
nothing), before the run's output folder is locked (a worker holds none of its files).

Where there is no fork (Windows, macOS' default), or the command already runs threads, or a
process cannot be made or dies, the figures are made in the command's own process, as they
were: the same files, later.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import TracebackType
from typing import Any

Call = tuple[str, tuple[Any, ...]]
"""Work for a worker: a module-level function as ``"module:function"`` and its arguments.

Named rather than passed, so that the command hands over a figure without importing matplotlib."""


def call(name: str, *arguments: Any) -> Any:
    """Import the module of ``name`` (``"module:function"``) and call its function with ``arguments``."""
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)(*arguments)


def make_calls(calls: Sequence[Call]) -> None:
    """Make ``calls`` in order, here (in a worker, or in the command where there is none)."""
    for name, arguments in calls:
        call(name, *arguments)


def _get_ready(warm_ups: Sequence[str]) -> None:
    """A worker's start: leave Ctrl-C and SIGTERM to the command (which stops it), then its warm-ups."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for name in warm_ups:
        try:
            call(name)
        except Exception:  # noqa: BLE001, S112 - the work's own call fails again, where it is told
            continue


class FigureWorkers:
    """Processes that make figures for the command (a context manager); leaving it waits for them.

    They start with :meth:`start`; until then, and where they cannot, the work handed over is
    made at once in the command's own process.

    Parameters
    ----------
    warm_ups : Sequence[str]
        Per worker, the functions (``"module:function"``, no arguments) it calls at its start.

    Leaving the block waits for all the work handed over and raises the first error in it;
    when the block is left by an exception, the work is still waited for (a failed run's
    figures of the rows it made), and its errors give way to that exception.

    """

    def __init__(self, *warm_ups: Sequence[str]) -> None:
        self.warm_ups = warm_ups
        self._pools: list[ProcessPoolExecutor] = []
        self._pending: list[tuple[Future[None], Sequence[Call]]] = []

    @property
    def running(self) -> bool:
        """Whether work handed over is made in the workers (else in the command, at once)."""
        return bool(self._pools)

    def __enter__(self) -> FigureWorkers:
        return self

    def start(self) -> None:
        """Fork the workers, where the platform forks and no other thread runs yet (once)."""
        if self._pools or not self.warm_ups:
            return
        if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
            context = multiprocessing.get_context("fork")
            try:
                for warm_ups in self.warm_ups:
                    pool = ProcessPoolExecutor(1, context, initializer=_get_ready, initargs=(warm_ups,))
                    self._pools.append(pool)
                    pool.submit(os.getpid)  # (forks now, before the run starts a thread)
            except OSError:  # no process to be had (a limit on processes): all is made here
                self._close()

    def hand_over(self, worker: int, calls: Sequence[Call]) -> None:
        """Have worker number ``worker`` make ``calls`` (their arguments pickled once), or make them here."""
        if not calls:
            return
        if self._pools:
            try:
                self._pending.append((self._pools[worker].submit(make_calls, calls), calls))
                return
            except (BrokenProcessPool, RuntimeError):  # that worker died before
                pass
        make_calls(calls)

    def wait(self) -> None:
        """Wait for the work handed over; make here that of a worker that died; raise the first error."""
        pending, self._pending = self._pending, []
        error: Exception | None = None
        for future, calls in pending:
            try:
                try:
                    future.result()
                except BrokenProcessPool:  # killed (out of memory, a signal): its work is made here
                    make_calls(calls)
            except Exception as failed:  # noqa: BLE001 - raised below, after the rest is waited for
                error = error or failed
        if error is not None:
            raise error

    def _close(self) -> None:
        pools, self._pools = self._pools, []
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        try:
            if kind is None:
                self.wait()
            else:
                try:
                    self.wait()
                except Exception:  # noqa: BLE001, S110 - the block's own exception is the one to tell
                    pass
        finally:
            self._close()
