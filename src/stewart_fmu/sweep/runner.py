"""Running a sweep's runs as Dask tasks, on a local cluster or an existing one, resumably.

Each finished run's row is written at once (``DIR/rows/<run id>.json``, atomically), so an
interrupted sweep loses nothing that finished and ``--resume`` runs only what is missing. A
task whose worker dies is rescheduled by Dask on another worker; a task that raises (a bug,
not a failed run, which is a row with its error) is retried once. At the end the rows are
gathered, in the sweep's order, into ``runs.parquet`` and ``runs.csv``, with ``sweep.json``
and the plots.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

from stewart_fmu.cosim.results_folder import ResultsFolder, write_json
from stewart_fmu.files import atomic_path
from stewart_fmu.sweep import SCHEDULER_TIMEOUT_S
from stewart_fmu.sweep.spec import Run, Sweep, SweepError
from stewart_fmu.sweep.task import STATUS_COMPLETED, STATUS_ERROR, STATUS_FAILED, run_one, run_row

ROWS, ATTEMPTS, KEPT = "rows", "attempts", "runs"


class InterruptedSweepError(SweepError):
    """Ctrl-C during a sweep: the finished runs are kept (exit status 130)."""

    exit_status = 130


RUNS_PARQUET, RUNS_CSV, SWEEP_JSON = "runs.parquet", "runs.csv", "sweep.json"


def _versions() -> dict[str, str]:
    import casadi
    import dask
    import distributed
    import fmpy

    from stewart_fmu import __name__ as package

    try:
        from importlib.metadata import version

        ours = version("stewart-fmu")
    except Exception:  # noqa: BLE001 - a checkout without metadata
        ours = "unknown"
    return {
        package: ours,
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "fmpy": fmpy.__version__,
        "dask": dask.__version__,
        "distributed": distributed.__version__,
    }


def _client(workers: int | None, scheduler: str | None, timeout: float = SCHEDULER_TIMEOUT_S) -> tuple[Any, Any]:
    """A Dask client, and the local cluster it made (None for an existing scheduler)."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=f"{timeout}s"), None
        except (OSError, TimeoutError, ValueError, TypeError) as error:
            detail = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise SweepError(f"--scheduler {scheduler}: cannot connect within {timeout:g} s ({detail})") from None
    count = (os.cpu_count() or 1) if workers is None else workers
    cluster = LocalCluster(
        n_workers=count, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
    )
    return Client(cluster), cluster


def _dashboard(client: Any) -> str | None:
    try:
        import bokeh  # noqa: F401 - the dashboard needs it
    except ImportError:
        return None
    return client.dashboard_link


def run_sweep(
    sweep: Sweep,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    keep_results: bool = False,
    progress: bool = True,
    say: Callable[[str], None] = print,
    scheduler_timeout: float = SCHEDULER_TIMEOUT_S,
    run_figures: bool = True,
) -> pd.DataFrame:
    """Run every run of ``sweep`` not yet in ``out`` and gather the rows (see the module's docstring).

    ``keep_results`` keeps each run's results in ``out/runs/<run id>/``, with its figures unless
    not ``run_figures``.

    On ``resume`` a row file that cannot be read back (cut short, not a run's row) is said,
    moved aside (``<run id>.json.corrupt``) and its run done again.

    Raises
    ------
    SweepError
        ``workers`` below 1, ``out`` holds another sweep's rows (without ``resume``), or the scheduler
        cannot be reached.

    """
    if workers is not None and workers < 1:
        raise SweepError(f"--workers {workers}; allowed: 1 or more")
    with ResultsFolder(out, RUNS_CSV) as folder:
        rows_dir, attempts_dir = out / ROWS, out / ATTEMPTS
        rows_dir.mkdir(exist_ok=True)
        attempts_dir.mkdir(exist_ok=True)
        done = _finished_runs(rows_dir, say) if resume else {path.stem for path in rows_dir.glob("*.json")}
        if done and not resume:
            raise SweepError(f"{out} holds {len(done)} runs of a sweep already; add --resume, or give another --out")
        todo = [run for run in sweep.runs if run.run_id not in done]
        description = {**sweep.description(), "versions": _versions()}
        write_json(out / SWEEP_JSON, description)
        say(
            f"sweep {sweep.path.name}: {len(sweep.runs)} runs, {len(sweep.runs) - len(todo)} done already, "
            f"{len(todo)} to run"
        )
        if todo:
            start = time.perf_counter()
            try:
                keeping = (keep_results, run_figures)
                _run_tasks(sweep, todo, out, (workers, scheduler, scheduler_timeout), keeping, progress, say)
            except KeyboardInterrupt:
                kept = len(list((out / ROWS).glob("*.json")))
                raise InterruptedSweepError(
                    f"sweep interrupted: {kept} of {len(sweep.runs)} runs are in {out}; --resume runs the rest"
                ) from None
            # From the cluster's start to the last run's row: what this sweep's runs cost.
            timing = {"tasks_wall_time_s": time.perf_counter() - start, "tasks_run": len(todo)}
            write_json(out / SWEEP_JSON, {**description, **timing})
        frame = gather(sweep, out)
        with atomic_path(out / RUNS_PARQUET) as temporary:
            frame.to_parquet(temporary, index=False)
        folder.finish(frame)  # runs.csv, written atomically
    from stewart_fmu.sweep.plots import plot_sweep

    for path in plot_sweep(sweep, frame, out):
        say(f"wrote {path}")
    return frame


def _finished_runs(rows_dir: Path, say: Callable[[str], None]) -> set[str]:
    """The run ids whose row files read back as rows; the others are said and moved aside."""
    done = set()
    for path in sorted(rows_dir.glob("*.json")):
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
            if not (isinstance(row, dict) and row.get("run_id") == path.stem):
                raise ValueError("not a run's row")
        except (ValueError, UnicodeDecodeError, OSError) as error:
            why = str(error).splitlines()[0][:80] if str(error) else type(error).__name__
            path.replace(path.with_name(path.name + ".corrupt"))
            say(f"warning: {path} is not a run's row ({why}): moved aside, its run is done again")
            continue
        done.add(path.stem)
    return done


def _run_tasks(
    sweep: Sweep,
    todo: list[Run],
    out: Path,
    cluster_options: tuple[int | None, str | None, float],
    keeping: tuple[bool, bool],
    progress: bool,
    say: Callable[[str], None],
) -> None:
    from dask.distributed import as_completed

    client, cluster = _client(*cluster_options)
    try:
        link = _dashboard(client)
        if link:
            say(f"Dask dashboard: {link}")
        keep_results, figures = keeping
        keep = str(out / KEPT) if keep_results else None
        if sweep.cost is not None:  # (sorted is stable: runs of one cost keep the sweep's order)
            todo = sorted(todo, key=sweep.cost, reverse=True)
        futures = {
            client.submit(
                run_one,
                run,
                sweep.stop_time,
                str(out / ATTEMPTS),
                keep,
                figures,
                key=f"run-{run.run_id}",
                pure=False,
                retries=1,
            ): run
            for run in todo
        }
        failed = 0
        with tqdm(total=len(todo), desc="sweep", unit="run", disable=not progress) as bar:
            for future in as_completed(futures):
                run = futures[future]
                try:
                    row = future.result()
                except Exception as error:  # noqa: BLE001 - a bug in a task: a row with its error, not the end
                    row = {**run_row(run), "status": STATUS_ERROR, "error": f"{type(error).__name__}: {error}"}
                failed += row["status"] in (STATUS_FAILED, STATUS_ERROR)
                write_json(out / ROWS / f"{run.run_id}.json", row)
                bar.set_postfix(failed=failed)
                bar.update()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def gather(sweep: Sweep, out: Path) -> pd.DataFrame:
    """The rows of ``sweep``'s runs found in ``out``, in the sweep's order, with their attempt counts."""
    attempts: dict[str, int] = {}
    for marker in (out / ATTEMPTS).iterdir():
        run_id = marker.name.split(".")[0]
        attempts[run_id] = attempts.get(run_id, 0) + 1
    rows = []
    for run in sweep.runs:
        path = out / ROWS / f"{run.run_id}.json"
        if path.is_file():
            row = json.loads(path.read_text())
            row["attempts"] = attempts.get(run.run_id, 1)
            rows.append(row)
    return pd.DataFrame(rows)


def sweep_summary(frame: pd.DataFrame, elapsed: float) -> str:
    """One line: runs, failures, retried runs, wall time."""
    failed = int((frame["status"] != STATUS_COMPLETED).sum()) if len(frame) else 0
    retried = int((frame["attempts"] > 1).sum()) if "attempts" in frame else 0
    return f"{len(frame)} runs, {failed} failed, {retried} retried, in {elapsed:.1f} s"
