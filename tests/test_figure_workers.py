"""A run's figure workers: work made in other processes, errors told, a dead worker's work made here."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import reference_scenario

from stewart_fmu.cosim.figure_workers import FORKS, FigureWorkers

WORK = textwrap.dedent(
    """
    import os
    from pathlib import Path


    def write_pid(path):
        Path(path).write_text(str(os.getpid()))


    def fail(message):
        raise ValueError(message)


    def die_in_a_worker(command, path):
        if os.getpid() != command:
            os._exit(1)  # (as the kernel's out-of-memory killer would end it)
        write_pid(path)


    def mark():
        os.environ["WARMED"] = "1"


    def mark_again():
        os.environ["WARMED"] += " again"


    def write_warmed(path):
        Path(path).write_text(os.environ.get("WARMED", "0"))
    """
)


IMPORT = "from stewart_fmu.cosim.figure_workers import FigureWorkers"


def _in_a_fresh_process(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    """Run ``body`` in a new Python (one thread, as a command starts), with the functions of ``WORK`` as ``work``."""
    (tmp_path / "work.py").write_text(WORK)
    start = f"import os, sys\nsys.path.insert(0, {str(tmp_path)!r})\nimport work\n{IMPORT}\n"
    code = start + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)


needs_fork = pytest.mark.skipif(not FORKS, reason="the workers are forks")


@needs_fork
def test_work_is_made_in_the_workers_after_their_warm_ups_and_waited_for(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        with FigureWorkers((), ("work:mark",)) as workers:
            workers.start()
            assert workers.running
            workers.hand_over(0, [("work:write_pid", ("first",))])
            workers.hand_over(1, [("work:write_pid", ("second",)), ("work:write_warmed", ("warmed",))])
        assert not workers.running  # (left: the processes are gone)
        print(os.getpid(), os.environ.get("WARMED", "0"))
        """,
    )
    assert result.returncode == 0, result.stderr
    command, warmed_here = result.stdout.split()
    pids = {(tmp_path / "first").read_text(), (tmp_path / "second").read_text()}
    assert command not in pids and len(pids) == 2  # two processes, neither the command
    assert (tmp_path / "warmed").read_text() == "1" and warmed_here == "0"  # its own warm-up, not the command's


@needs_fork
def test_the_second_worker_starts_with_what_the_first_readied_and_adds_its_own(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        with FigureWorkers(("work:mark",), ("work:mark_again",)) as workers:
            workers.start()
            workers.hand_over(0, [("work:write_warmed", ("first",))])
            workers.hand_over(1, [("work:write_warmed", ("second",))])
        print(os.environ.get("WARMED", "0"))
        """,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "first").read_text() == "1"  # the first's own
    assert (tmp_path / "second").read_text() == "1 again"  # the first's, which it forked, then its own
    assert result.stdout.strip() == "0"  # neither is the command's


def test_before_start_and_with_threads_running_the_work_is_made_here(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        import threading
        with FigureWorkers(()) as workers:
            workers.hand_over(0, [("work:write_pid", ("before",))])  # at once: not started
        release = threading.Event()
        other = threading.Thread(target=release.wait)
        other.start()
        with FigureWorkers(()) as workers:
            workers.start()  # a fork would copy this thread alone, amid whatever the other holds
            assert not workers.running
            workers.hand_over(0, [("work:write_pid", ("threads",))])
        release.set()
        print(os.getpid())
        """,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "before").read_text() == (tmp_path / "threads").read_text() == result.stdout.strip()


@needs_fork
def test_a_dead_workers_work_is_made_here(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        with FigureWorkers(()) as workers:
            workers.start()
            workers.hand_over(0, [("work:die_in_a_worker", (os.getpid(), "made"))])
            workers.wait()
            workers.hand_over(0, [("work:write_pid", ("after",))])  # the worker is gone: made here at once
        print(os.getpid())
        """,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "made").read_text() == (tmp_path / "after").read_text() == result.stdout.strip()


@needs_fork
def test_the_first_error_is_raised_when_the_block_ends_after_the_rest_is_made(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        try:
            with FigureWorkers((), ()) as workers:
                workers.start()
                workers.hand_over(0, [("work:fail", ("the first",))])
                workers.hand_over(1, [("work:fail", ("the second",))])
                workers.hand_over(0, [("work:write_pid", ("later",))])
        except ValueError as error:
            print(error)
        """,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "the first" and (tmp_path / "later").exists()


def test_without_workers_an_error_is_raised_at_once() -> None:
    with FigureWorkers(()) as workers, pytest.raises(ValueError, match="at once"):
        workers.hand_over(0, [(f"{__name__}:_fail", ("at once",))])


def _fail(message: str) -> None:
    raise ValueError(message)


@needs_fork
def test_an_exception_in_the_block_wins_over_the_works_errors_and_the_work_is_still_made(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        try:
            with FigureWorkers(()) as workers:
                workers.start()
                workers.hand_over(0, [("work:fail", ("the work's",))])
                workers.hand_over(0, [("work:write_pid", ("made",))])
                raise KeyError("the block's own")
        except KeyError as error:
            print(error, os.getpid())
        """,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('"the block\'s own"') and (tmp_path / "made").exists()
    assert (tmp_path / "made").read_text() != result.stdout.split()[-1]


@needs_fork
@pytest.mark.parametrize("cap, drawn_here", [(None, []), (10, ["matplotlib", "plotly"])], ids=["short", "long"])
def test_a_run_command_leaves_its_figures_and_report_to_the_workers_unless_it_is_long(
    tmp_path: Path, fmu_dir: Path, cap: int | None, drawn_here: list[str]
) -> None:
    folder, out = reference_scenario(tmp_path, "circle", "pid", fmu_dir), tmp_path / "out"
    code = textwrap.dedent(
        f"""
        import sys
        import stewart_fmu.cosim.run
        from stewart_fmu.cli import main
        if {cap} is not None:
            stewart_fmu.cosim.run.HANDED_OVER_ROWS = {cap}  # (51 rows: a "long" run, drawn here)
        status = main(["run", {str(folder)!r}, "--out", {str(out)!r}, "--stop-time", "0.5", "--no-progress"])
        print(sorted({{"matplotlib", "plotly"}} & set(sys.modules)))
        raise SystemExit(status)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == str(drawn_here)  # a short run shares its interpreter with no drawing
    for name in ("tracking.png", "path_3d.png", "errors.png", "forces.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "plotly" in (out / "report.html").read_text()


@needs_fork
def test_no_worker_outlives_a_command_that_is_killed(tmp_path: Path) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        import signal
        workers = FigureWorkers((), ())
        workers.start()
        workers.hand_over(0, [("work:write_pid", ("first",))])
        workers.hand_over(1, [("work:write_pid", ("second",))])
        workers.wait()  # (both are up, the second forked by the first)
        os.kill(os.getpid(), signal.SIGKILL)  # (no block left, no atexit: the kernel closes its pipes)
        """,
    )
    assert result.returncode == -signal.SIGKILL
    pids = [int((tmp_path / name).read_text()) for name in ("first", "second")]
    assert len(set(pids)) == 2
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{pid}").exists() for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(Path(f"/proc/{pid}").exists() for pid in pids)  # each saw its pipe end and ended


@needs_fork
def test_a_first_worker_ended_by_sigterm_ends_and_reaps_the_second_before_the_command_goes_on(
    tmp_path: Path,
) -> None:
    result = _in_a_fresh_process(
        tmp_path,
        """
        import signal
        from pathlib import Path
        with FigureWorkers((), ()) as workers:
            workers.start()
            workers.hand_over(0, [("work:write_pid", ("first",))])
            workers.hand_over(1, [("work:write_pid", ("second",))])
            workers.wait()
            os.kill(int(Path("first").read_text()), signal.SIGTERM)
        # (left: the first joined, which reaped the second before it died)
        print(*[Path(f"/proc/{Path(name).read_text()}").exists() for name in ("first", "second")])
        """,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "False"]  # neither outlives the block, not even as a zombie
