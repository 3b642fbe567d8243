"""Sweep throughput: the same runs on a 2-worker Dask LocalCluster against one after the other in this process.

Three ways to do the same ``count`` runs (trajectory II with the NMPC, platform masses from
1.5 to 2 kg, 3 s each):

- serial: one after the other in this process (the baseline);
- two plain processes, each doing half of them one after the other (what this machine's two
  cores give without any scheduler);
- the sweep: ``run_sweep`` on a LocalCluster of two single-threaded worker processes, started
  beforehand (its start-up is printed apart).

Printed: the speed-up of the sweep over serial, its efficiency against the two plain
processes, the overhead per task (the sweep's wall time times its workers, less the runs' own
wall times, per run, against a run's mean), and the cost per run for each count
(``--counts 16 64``; a count of 256 costs about 4 x the 64's).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import tempfile
import time
from pathlib import Path

from dask.distributed import LocalCluster

from stewart_fmu.sweep.check import check_sweep
from stewart_fmu.sweep.runner import run_sweep
from stewart_fmu.sweep.spec import Run, load_sweep
from stewart_fmu.sweep.task import run_one

ROOT = Path(__file__).resolve().parents[1]


def _sweep_file(folder: Path, count: int, stop_time: float) -> Path:
    masses = ", ".join(f"{1.5 + 0.5 * i / max(1, count - 1):.6f}" for i in range(count))
    path = folder / f"bench_{count}.toml"
    path.write_text(
        f'[sweep]\nscenarios = ["{ROOT / "scenarios" / "circle_osc_nmpc"}"]\nstop_time = {stop_time}\n'
        f'[grid]\n"platform.m_platform" = [{masses}]\n'
    )
    return path


def _serially(runs: list[Run], stop_time: float, attempts: str) -> None:
    for run in runs:
        run_one(run, stop_time, attempts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--stop-time", type=float, default=3.0, help="simulated seconds per run")
    args = parser.parse_args()
    workers = 2
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder)
        start = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        print(f"LocalCluster of {workers} workers started in {time.perf_counter() - start:.1f} s", flush=True)
        try:
            for count in args.counts:
                sweep = check_sweep(load_sweep(_sweep_file(base, count, args.stop_time)))
                attempts = base / f"attempts_{count}"
                attempts.mkdir()
                start = time.perf_counter()
                _serially(sweep.runs, args.stop_time, str(attempts))
                serial = time.perf_counter() - start

                start = time.perf_counter()
                halves = [sweep.runs[i::workers] for i in range(workers)]
                processes = [
                    multiprocessing.get_context("spawn").Process(
                        target=_serially, args=(half, args.stop_time, str(attempts))
                    )
                    for half in halves
                ]
                for process in processes:
                    process.start()
                for process in processes:
                    process.join()
                plain = time.perf_counter() - start

                start = time.perf_counter()
                frame = run_sweep(
                    sweep,
                    base / f"out_{count}",
                    scheduler=cluster.scheduler_address,
                    progress=False,
                    say=lambda _: None,
                )
                parallel = time.perf_counter() - start
                tasks = json.loads((base / f"out_{count}" / "sweep.json").read_text())["tasks_wall_time_s"]
                busy = frame["wall_time_s"].sum()
                overhead = (tasks * workers - busy) / count  # the tasks alone, not the gathering and plots
                mean_run = busy / count
                print(
                    f"{count} runs of {args.stop_time:g} s: serial {serial:.1f} s; two plain processes {plain:.1f} s "
                    f"(x{serial / plain:.2f}); sweep {parallel:.1f} s: speed-up x{serial / parallel:.2f}, "
                    f"{100 * plain / parallel:.0f} % of the plain processes' throughput; a run takes "
                    f"{mean_run:.2f} s in a worker, {serial / count:.2f} s alone; overhead per task {overhead:.3f} s "
                    f"= {100 * overhead / mean_run:.1f} % of a run (the tasks took {tasks:.1f} s, the rest "
                    f"{parallel - tasks:.1f} s: gathering the rows, files and plots); {parallel / count:.3f} s per run",
                    flush=True,
                )
        finally:
            cluster.close()


if __name__ == "__main__":
    main()
