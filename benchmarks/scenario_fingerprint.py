"""Run the eight reference scenarios and keep every recorded value at full precision, or compare two such runs.

A behaviour-preserving change must leave the forces and poses of every scenario where they
were. ``results.csv`` holds 12 significant digits (1e-11 N on a 20 N force), too coarse for
a 1e-12 check, so this keeps the master's tables in an ``.npz`` file::

    python benchmarks/scenario_fingerprint.py save before.npz      # before the change
    python benchmarks/scenario_fingerprint.py save after.npz       # after it (FMUs rebuilt)
    python benchmarks/scenario_fingerprint.py diff before.npz after.npz

``diff`` prints, per scenario, the largest absolute difference in the leg forces and in the
pose (wall-time columns left out) and exits 1 when any exceeds ``--tolerance`` (1e-12).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from stewart_fmu.cosim.catalogue import scenario_names
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.model.platform import FORCE_NAMES, POSE_NAMES

ROOT = Path(__file__).resolve().parents[1]


def save(target: Path, stop_time: float | None) -> None:
    arrays = {}
    for name in scenario_names():
        start = time.perf_counter()
        frame = Master(load_scenario(ROOT / "scenarios" / name), progress=False).run(stop_time)
        arrays[f"{name}/columns"] = np.array(frame.columns, dtype=str)
        arrays[f"{name}/values"] = frame.to_numpy()
        print(f"{name}: {len(frame) - 1} steps in {time.perf_counter() - start:.1f} s", flush=True)
    np.savez_compressed(target, **arrays)
    print(f"wrote {target}")


def _table(data: np.lib.npyio.NpzFile, name: str) -> dict[str, np.ndarray]:
    columns, values = data[f"{name}/columns"], data[f"{name}/values"]
    return {str(c): values[:, i] for i, c in enumerate(columns)}


def diff(before: Path, after: Path, tolerance: float) -> int:
    old, new = np.load(before), np.load(after)
    worst = 0.0
    print("| scenario | steps | max abs difference, forces (N) | max abs difference, pose (m, rad) |")
    print("|---|---|---|---|")
    for name in scenario_names():
        a, b = _table(old, name), _table(new, name)
        if a.keys() != b.keys() or len(a["time"]) != len(b["time"]):
            print(f"| {name} | columns or steps differ: {sorted(a.keys() ^ b.keys())} | | |")
            return 1
        forces = max(float(np.max(np.abs(a[f"platform.{f}"] - b[f"platform.{f}"]))) for f in FORCE_NAMES)
        pose = max(float(np.max(np.abs(a[f"platform.{p}"] - b[f"platform.{p}"]))) for p in POSE_NAMES)
        worst = max(worst, forces, pose)
        print(f"| {name} | {len(a['time']) - 1} | {forces:.3g} | {pose:.3g} |")
    print(f"largest difference {worst:.3g} (tolerance {tolerance:g})")
    return 0 if worst <= tolerance else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    saving = commands.add_parser("save")
    saving.add_argument("target", type=Path)
    saving.add_argument("--stop-time", type=float)
    comparing = commands.add_parser("diff")
    comparing.add_argument("before", type=Path)
    comparing.add_argument("after", type=Path)
    comparing.add_argument("--tolerance", type=float, default=1e-12)
    args = parser.parse_args()
    if args.command == "save":
        save(args.target, args.stop_time)
        return 0
    return diff(args.before, args.after, args.tolerance)


if __name__ == "__main__":
    sys.exit(main())
