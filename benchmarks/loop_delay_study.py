"""The NMPC in every host and loop: RMS position error after 1 s per trajectory, and whether a leg left its stroke.

The table of issue 23, for whatever the NMPC's defaults are now::

    python benchmarks/loop_delay_study.py [--seconds 6] [--trajectory circle_osc] [--case jacobi]

Cases: our master in Gauss-Seidel and in Jacobi order; libcosim and ecos (Jacobi); the
scenario exported as one FMU and run by fmpy's ``simulate_fmu``; the Sensors FMU between plant
and controller with ``delay_samples`` 1 and 2, in both orders. Nothing is bound for the NMPC
beyond the reference scenarios' own bindings.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from stewart_fmu.cosim.container import export_container
from stewart_fmu.cosim.engines import ENGINES
from stewart_fmu.cosim.master import StoppedRunError
from stewart_fmu.cosim.metrics import compute_metrics
from stewart_fmu.cosim.run_options import RunOptions
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario
from stewart_fmu.names import CONTROLLER
from stewart_fmu.studies.catalogue import LoopSpec, system_xml
from stewart_fmu.trajectories import TRAJECTORIES

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "gauss-seidel": ("master", "gauss-seidel", 0),
    "jacobi": ("master", "jacobi", 0),
    "libcosim": ("libcosim", "jacobi", 0),
    "ecos": ("ecos", "jacobi", 0),
    "container": ("container", "jacobi", 0),
    "sensors delay 1, gauss-seidel": ("master", "gauss-seidel", 1),
    "sensors delay 2, gauss-seidel": ("master", "gauss-seidel", 2),
    "sensors delay 1, jacobi": ("master", "jacobi", 1),
    "sensors delay 2, jacobi": ("master", "jacobi", 2),
}


def _scenario(folder: Path, trajectory: str, delay: int, stop: float) -> Path:
    sensors = {"sensors": {"delay_samples": delay}} if delay else {}
    loop = LoopSpec(trajectory, "nmpc", parameters=sensors, sensors=bool(delay))
    folder.mkdir(parents=True, exist_ok=True)
    text = system_xml(f"{trajectory}_nmpc", [loop], fmu_folder=str(ROOT / "fmus"), stop_time=stop)
    (folder / SSD_FILE).write_text(text)
    return folder


def _container_run(folder: Path, stop: float) -> pd.DataFrame:
    from fmpy import simulate_fmu

    fmu = export_container(folder, folder / "scenario.fmu")
    result = simulate_fmu(str(fmu), stop_time=stop, output_interval=0.01)
    frame = pd.DataFrame({name: result[name] for name in result.dtype.names})
    return frame


def run_case(case: str, trajectory: str, seconds: float, work: Path) -> dict:
    engine, order, delay = CASES[case]
    folder = _scenario(work / f"{trajectory}_{case.replace(' ', '_').replace(',', '')}", trajectory, delay, seconds)
    start = time.perf_counter()
    failure = ""
    try:
        if engine == "container":
            frame = _container_run(folder, seconds)
        else:
            runner = ENGINES[engine]
            scenario = load_scenario(folder)
            frame = runner.run(scenario, order, RunOptions(seconds, order, False, lambda _: None, engine), None)
    except StoppedRunError as stopped:
        frame, failure = stopped.frame, str(stopped).split("failed: ")[-1][:70]
    metrics = compute_metrics(frame) if len(frame) > 1 else {}
    row = {
        "case": case,
        "trajectory": trajectory,
        "rms_after_1s_mm": 1e3 * (metrics.get("rms_position_error_after_1s_m") or np.nan),
        "run": failure or "completed",
        "wall_s": time.perf_counter() - start,
    }
    delays = [c for c in frame.columns if c == f"{CONTROLLER}.loop_delay"]
    if delays:
        values = frame[delays[0]].to_numpy()[1:]
        row["delay_in_use"] = int(values[-1]) if len(values) else -1
        row["delay_switches"] = int(np.count_nonzero(np.diff(values))) if len(values) > 1 else 0
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--trajectory", action="append", choices=list(TRAJECTORIES))
    parser.add_argument("--case", action="append", choices=list(CASES))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="loop_delay_") as temp:
        for case in args.case or CASES:
            for trajectory in args.trajectory or TRAJECTORIES:
                row = run_case(case, trajectory, args.seconds, Path(temp))
                rows.append(row)
                print(
                    f"{case:32s} {trajectory:10s} {row['rms_after_1s_mm']:9.4f} mm  {row['run'][:40]:40s}"
                    + (
                        f" delay {row['delay_in_use']} ({row['delay_switches']} switches)"
                        if "delay_in_use" in row
                        else ""
                    )
                    + f"  {row['wall_s']:.0f} s",
                    flush=True,
                )
    table = pd.DataFrame(rows)
    print()
    print(table.pivot(index="case", columns="trajectory", values="rms_after_1s_mm").round(4).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
