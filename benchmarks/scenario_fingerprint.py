"""Run every scenario through ``stewart-fmu run`` and keep its results, or compare two such runs.

A behaviour-preserving change must leave every recorded value of every scenario where it was.
This runs the reference scenarios (``scenarios/*/``) and the robustness ones
(``scenarios/robustness/*/``), found on disk, each with ``stewart-fmu run --stop-time S`` in a
process of its own, and keeps their ``results.csv`` (written exactly: the shortest repr of each
float) and exit status in an ``.npz`` file::

    python benchmarks/scenario_fingerprint.py save before.npz      # before the change
    python benchmarks/scenario_fingerprint.py save after.npz       # after it (FMUs rebuilt)
    python benchmarks/scenario_fingerprint.py diff before.npz after.npz

``diff`` prints, per scenario, the largest absolute difference over every recorded column but
the controller's wall times, and exits 1 when any exceeds ``--tolerance`` (1e-12), when the
columns or steps differ, or when a run ended differently.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
WALL_TIMES = ("controller.solve_time", "controller.preparation_time")
"""Recorded columns that are wall times: no two runs agree on them."""


def scenario_folders(scenarios: Path) -> list[Path]:
    """Every scenario folder: the reference ones, then the robustness ones."""
    found = sorted(p.parent for p in scenarios.glob("*/SystemStructure.ssd"))
    return found + sorted(p.parent for p in scenarios.glob("robustness/*/SystemStructure.ssd"))


def _run(folder: Path, out: Path, stop_time: float) -> tuple[str, int, pd.DataFrame | None]:
    command = [sys.executable, "-m", "stewart_fmu.cli", "run", str(folder), "--out", str(out)]
    command += ["--stop-time", repr(stop_time), "--no-progress"]
    status = subprocess.run(command, capture_output=True, text=True, check=False).returncode
    results = out / "results.csv"
    return folder.name, status, pd.read_csv(results) if results.is_file() else None


def save(target: Path, stop_time: float, jobs: int) -> None:
    folders = scenario_folders(ROOT / "scenarios")
    arrays: dict[str, np.ndarray] = {}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fingerprint_") as work, ThreadPoolExecutor(jobs) as pool:
        runs = [pool.submit(_run, folder, Path(work) / folder.name, stop_time) for folder in folders]
        for done, future in enumerate(runs, start=1):
            name, status, frame = future.result()
            arrays[f"{name}/status"] = np.array(status)
            if frame is not None:
                arrays[f"{name}/columns"] = np.array(frame.columns, dtype=str)
                arrays[f"{name}/values"] = frame.to_numpy(dtype=float)
            print(f"[{done}/{len(folders)}] {name}: exit {status}, {time.perf_counter() - start:.0f} s", flush=True)
    np.savez_compressed(target, **arrays)
    print(f"wrote {target}")


def _names(data: np.lib.npyio.NpzFile) -> list[str]:
    return sorted({key.split("/")[0] for key in data.files})


def _table(data: np.lib.npyio.NpzFile, name: str) -> dict[str, np.ndarray] | None:
    if f"{name}/columns" not in data.files:
        return None
    columns, values = data[f"{name}/columns"], data[f"{name}/values"]
    return {str(c): values[:, i] for i, c in enumerate(columns) if str(c) not in WALL_TIMES}


def diff(before: Path, after: Path, tolerance: float) -> int:
    old, new = np.load(before), np.load(after)
    if _names(old) != _names(new):
        print(f"the scenarios differ: {sorted(set(_names(old)) ^ set(_names(new)))}")
        return 1
    worst, broken = 0.0, []
    print("| scenario | exit | steps | max abs difference | in column |")
    print("|---|---|---|---|---|")
    for name in _names(old):
        a, b = _table(old, name), _table(new, name)
        status = (int(old[f"{name}/status"]), int(new[f"{name}/status"]))
        if status[0] != status[1] or (a is None) != (b is None):
            broken.append(f"{name}: exit {status[0]} before, {status[1]} after")
            continue
        if a is None:
            continue
        if a.keys() != b.keys() or len(a["time"]) != len(b["time"]):
            broken.append(f"{name}: columns or steps differ ({sorted(a.keys() ^ b.keys())})")
            continue
        column, largest = max(((c, float(np.max(np.abs(a[c] - b[c]), initial=0.0))) for c in a), key=lambda e: e[1])
        worst = max(worst, largest)
        print(f"| {name} | {status[0]} | {len(a['time']) - 1} | {largest:.3g} | {column} |")
    for line in broken:
        print(f"DIFFERENT: {line}")
    print(f"{len(_names(old))} scenarios; largest difference {worst:.3g} (tolerance {tolerance:g})")
    return 0 if worst <= tolerance and not broken else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    saving = commands.add_parser("save")
    saving.add_argument("target", type=Path)
    saving.add_argument("--stop-time", type=float, default=2.0)
    saving.add_argument("--jobs", type=int, default=2, help="scenarios run at once (default 2)")
    comparing = commands.add_parser("diff")
    comparing.add_argument("before", type=Path)
    comparing.add_argument("after", type=Path)
    comparing.add_argument("--tolerance", type=float, default=1e-12)
    args = parser.parse_args()
    if args.command == "save":
        save(args.target, args.stop_time, args.jobs)
        return 0
    return diff(args.before, args.after, args.tolerance)


if __name__ == "__main__":
    sys.exit(main())
