"""A run's figures and report made in two processes beside the command, on both of the machine's cores.

A run's four PNG figures and its report used to follow the run on one core, for about as
long as a native loop's run itself (docs/benchmarks.md). :class:`FigureWorkers` are processes
forked before the run starts (a fork copies only the thread that calls it, so the first is
made while the command has no other thread). While the run runs, the first imports
matplotlib and draws a small figure (a process's first figure loads fonts), then forks the
second, which starts with all that and readies plotly; after the run they draw what they are
handed, side by side, while the command waits. The command itself then never imports
matplotlib or plotly, and its run shares no interpreter lock with that work. They are
started once the scenario is read and checked (a command refused for its input forks
nothing), before the run's output folder is locked (a worker holds none of its files).

Where there is no safe fork (Windows, macOS), or the command already runs threads, or a
process cannot be made or dies, the figures are made in the command's own process, as they
were: the same files, later.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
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


def _warm_up(names: Sequence[str]) -> None:
    """Call each of ``names`` (a failure is left for the work's own call to meet again)."""
    for name in names:
        try:
            call(name)
        except Exception:  # noqa: BLE001, S112 - the work's own call fails again, where it is told
            continue


def _first_worker(
    ends: Sequence[Connection], inherited: Sequence[Connection], warm_ups: Sequence[Sequence[str]]
) -> None:
    """The first worker: its warm-ups, then a fork of itself for each other worker, then its own work.

    The others are forked once the first's warm-ups are made, so that they start with what it
    imported (matplotlib, its fonts) rather than importing it again beside it and the run: on
    two cores, three processes importing at once slowed the run by a third. Each then makes
    its own warm-ups and serves its own pipe. The first reaps them when it ends, also when it
    dies of SIGTERM (the command reaps the first: none outlives the command).
    """
    for end in inherited:
        end.close()
    _take_signals()
    _warm_up(warm_ups[0])
    children: list[int] = []
    signal.signal(signal.SIGTERM, lambda number, frame: _end_with(children, number))
    for index in range(1, len(ends)):
        # (blocked over the fork: the handler then knows of every child it must end)
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        try:
            child = os.fork()
        except OSError:  # no process to be had: that pipe's end closes below, and its work is made in the command
            child = -1
        if child == 0:
            try:
                for number, end in enumerate(ends):
                    if number != index:
                        end.close()
                _take_signals()
                _warm_up(warm_ups[index])
                _serve(ends[index])
            finally:
                os._exit(0)  # (never back into the first worker's code, nor its exit handlers)
        if child > 0:
            children.append(child)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
        ends[index].close()
    try:
        _serve(ends[0])
    finally:  # (also when the command is gone mid-answer)
        # No handler's kill after a reap: that pid may be another process's by then.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        for child in children:
            os.waitpid(child, 0)


def _take_signals() -> None:
    """A worker's signals: SIGINT is the command's (it stops the run, then waits here); SIGTERM ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_SIGNALS)  # (blocked over the fork that made it)


def _end_with(children: Sequence[int], number: int) -> None:
    """End the first worker's ``children``, reap them, and die of signal ``number``."""
    for child in children:
        try:
            os.kill(child, signal.SIGTERM)
            os.waitpid(child, 0)
        except (ProcessLookupError, ChildProcessError):  # (reaped already)
            continue
    signal.signal(number, signal.SIG_DFL)
    os.kill(os.getpid(), number)


def _serve(connection: Connection) -> None:
    """Make each hand-over's calls, answering None or the error, until told to end or the command is gone."""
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
        self._process: multiprocessing.process.BaseProcess | None = None
        self._connections: list[Connection | None] = []
        self._pending: list[tuple[int, Sequence[Call]]] = []

    @property
    def running(self) -> bool:
        """Whether work handed over is made in the workers (else in the command, at once)."""
        return any(connection is not None for connection in self._connections)

    def __enter__(self) -> FigureWorkers:
        return self

    def start(self) -> None:
        """Fork the first worker, where the platform forks and no other thread runs (once); it forks the others.

        The fork is bare, with a pipe per worker: nothing here starts a thread, so the first
        worker, like the command, is a process of one thread when it forks the others.
        """
        if self._connections or not self.warm_ups:
            return
        if not FORKS or threading.active_count() > 1:
            return
        context = multiprocessing.get_context("fork")
        pipes = [context.Pipe() for _ in self.warm_ups]
        ours, theirs = [end for end, _ in pipes], [end for _, end in pipes]
        # Blocked over the fork: a signal then waits in the command, and no worker gets one
        # before it has its own handlers (a fork inherits the mask, not what is pending).
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS)
        try:
            process = context.Process(target=_first_worker, args=(theirs, ours, self.warm_ups), daemon=True)
            process.start()
        except OSError:  # no process to be had (a limit on processes): all is made here
            for end in ours:
                end.close()
            return
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            for end in theirs:
                end.close()
        self._process, self._connections = process, list(ours)

    def hand_over(self, worker: int, calls: Sequence[Call]) -> None:
        """Have worker number ``worker`` make ``calls`` (their arguments pickled once), or make them here."""
        if not calls:
            return
        connection = self._connections[worker] if worker < len(self._connections) else None
        if connection is not None:
            try:
                connection.send(list(calls))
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
            connection = self._connections[worker]
            try:
                if connection is None:
                    make_calls(calls)
                    continue
                try:
                    answer = connection.recv()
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
        """Forget a dead worker (the first worker reaps the others; :meth:`_close` reaps the first)."""
        connection, self._connections[worker] = self._connections[worker], None
        if connection is not None:
            connection.close()

    def _close(self) -> None:
        """Tell each worker to end and reap the first (which reaps the others); stop it if it does not end."""
        connections, self._connections = self._connections, []
        process, self._process = self._process, None
        for connection in connections:
            if connection is None:
                continue
            try:
                connection.send(None)
            except OSError:
                pass
            connection.close()
        if process is not None:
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
