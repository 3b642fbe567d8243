"""A run's figures and report made in two processes beside the command, on both of the machine's cores.

A run's four PNG figures and its report used to follow the run on one core, for about as
long as a native loop's run itself (docs/benchmarks.md). :class:`FigureWorkers` are processes
forked before the run starts (a fork copies only the thread that calls it, so they are made
while the command has no other thread). While the run runs they import matplotlib and plotly and draw a small
figure each (a process's first figure loads fonts and templates); after it they draw what
they are handed, side by side, while the command waits. The command itself then never
imports matplotlib or plotly, and its run shares no interpreter lock with that work. They are
started once the scenario is read and checked (a command refused for its input forks
nothing), before the run's output folder is locked (a worker holds none of its files).

Where there is no safe fork (Windows, macOS), or the command already runs threads, or a
process cannot be made or dies, the figures are made in the command's own process, as they
were: the same files, later.
"""

from __future__ import annotations

import importlib
import multiprocessing
import signal
import sys
import threading
from collections.abc import Sequence
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any

Call = tuple[str, tuple[Any, ...]]
"""Work for a worker: a module-level function as ``"module:function"`` and its arguments.

Named rather than passed, so that the command hands over a figure without importing matplotlib."""

FORKS = sys.platform == "linux"
"""Where a fork is safe to make: on macOS a forked child can crash in the system's libraries
(which is why Python spawns there by default); Windows has none."""
HELD_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
"""What the command blocks while it forks a worker."""
CLOSING_S = 30.0
"""How long the command waits for a worker to end after its last work before it stops it (s)."""


def call(name: str, *arguments: Any) -> Any:
    """Import the module of ``name`` (``"module:function"``) and call its function with ``arguments``."""
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)(*arguments)


def make_calls(calls: Sequence[Call]) -> None:
    """Make ``calls`` in order, here (in a worker, or in the command where there is none)."""
    for name, arguments in calls:
        call(name, *arguments)


def _serve(connection: Connection, inherited: Sequence[Connection], warm_ups: Sequence[str]) -> None:
    """A worker: its warm-ups, then each hand-over's calls, answering None or the error, until told to end.

    It first closes the command's ends of every pipe it inherited, so that it sees the end of
    its own when the command is gone (killed) and ends too.
    """
    for end in inherited:
        end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (Ctrl-C is the command's: it stops the run, then waits here)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_SIGNALS)  # (blocked by the command over the fork)
    for name in warm_ups:
        try:
            call(name)
        except Exception:  # noqa: BLE001, S112 - the work's own call fails again, where it is told
            continue
    while True:
        try:
            calls = connection.recv()
        except (EOFError, OSError):  # the command is gone
            return
        if calls is None:
            return
        answer: Exception | None = None
        try:
            make_calls(calls)
        except Exception as error:  # noqa: BLE001 - told to the command, which raises it
            answer = error
        try:
            connection.send(answer)
        except Exception:  # noqa: BLE001 - an error that does not pickle: told by its type and text
            connection.send(RuntimeError(f"{type(answer).__name__}: {answer}"))


class FigureWorkers:
    """Processes that make figures for the command (a context manager); leaving it waits for them.

    They start with :meth:`start`; until then, and where they cannot, the work handed over is
    made at once in the command's own process. Leaving the block waits for all the work
    handed over and raises the first error in it; when the block is left by an exception, the
    work is still waited for (a failed run's figures of the rows it made), and its errors give
    way to that exception.

    Parameters
    ----------
    warm_ups : Sequence[str]
        Per worker, the functions (``"module:function"``, no arguments) it calls at its start.

    """

    def __init__(self, *warm_ups: Sequence[str]) -> None:
        self.warm_ups = warm_ups
        self._workers: list[tuple[multiprocessing.process.BaseProcess, Connection] | None] = []
        self._pending: list[tuple[int, Sequence[Call]]] = []

    @property
    def running(self) -> bool:
        """Whether work handed over is made in the workers (else in the command, at once)."""
        return any(worker is not None for worker in self._workers)

    def __enter__(self) -> FigureWorkers:
        return self

    def start(self) -> None:
        """Fork the workers, where the platform forks and no other thread runs (once).

        Each is a bare fork with a pipe: nothing here starts a thread, so the second fork, like
        the first, copies a process of one thread.
        """
        if self._workers or not self.warm_ups:
            return
        if not FORKS or threading.active_count() > 1:
            return
        context = multiprocessing.get_context("fork")
        ends: list[Connection] = []
        # Blocked over the forks: a signal then waits in the command, and no worker gets one
        # before it has its own handlers (a fork inherits the mask, not what is pending).
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS)
        try:
            for warm_ups in self.warm_ups:
                ours, theirs = context.Pipe()
                ends.append(ours)
                process = context.Process(target=_serve, args=(theirs, tuple(ends), warm_ups), daemon=True)
                process.start()
                theirs.close()
                self._workers.append((process, ours))
        except OSError:  # no process to be had (a limit on processes): all is made here
            self._close()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def hand_over(self, worker: int, calls: Sequence[Call]) -> None:
        """Have worker number ``worker`` make ``calls`` (their arguments pickled once), or make them here."""
        if not calls:
            return
        held = self._workers[worker] if worker < len(self._workers) else None
        if held is not None:
            try:
                held[1].send(list(calls))
                self._pending.append((worker, calls))
                return
            except OSError:  # that worker died before
                self._lose(worker)
        make_calls(calls)

    def wait(self) -> None:
        """Wait for the work handed over; make here that of a worker that died; raise the first error."""
        pending, self._pending = self._pending, []
        error: Exception | None = None
        for worker, calls in pending:
            held = self._workers[worker]
            try:
                if held is None:
                    make_calls(calls)
                    continue
                try:
                    answer = held[1].recv()
                except (EOFError, OSError):  # killed (out of memory, a signal): its work is made here
                    self._lose(worker)
                    make_calls(calls)
                    continue
                if answer is not None:
                    raise answer
            except Exception as failed:  # noqa: BLE001 - raised below, after the rest is waited for
                error = error or failed
        if error is not None:
            raise error

    def _lose(self, worker: int) -> None:
        """Forget a dead worker (its process reaped)."""
        held, self._workers[worker] = self._workers[worker], None
        if held is not None:
            held[1].close()
            held[0].join()

    def _close(self) -> None:
        """Tell each worker to end and reap it; stop one that does not."""
        workers, self._workers = self._workers, []
        for held in workers:
            if held is None:
                continue
            process, connection = held
            try:
                connection.send(None)
            except OSError:
                pass
            connection.close()
            process.join(CLOSING_S)
            if process.is_alive():
                process.kill()
                process.join()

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
