"""`stewart-fmu compare`: the eight scenarios run, each run's plots drawn beside the next run, the table and figures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
from conftest import reference_scenario

from stewart_fmu.studies.catalogue import scenario_names
from stewart_fmu.trajectories import TRAJECTORIES


def test_compare_writes_every_run_its_plots_and_the_comparison(tmp_path: Path, fmu_dir: Path) -> None:
    scenarios, out = tmp_path / "scenarios", tmp_path / "out"
    for name in scenario_names():
        reference_scenario(scenarios, *name.rsplit("_", 1), fmu_dir)
    # In a fresh process, which has no thread before its first run: its figure workers start.
    options = ["--scenarios", str(scenarios), "--out", str(out), "--stop-time", "0.3", "--no-movies", "--no-progress"]
    code = f"from stewart_fmu.cli import main\nraise SystemExit(main({['compare', *options]!r}))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    for name in scenario_names():
        for figure in ("tracking.png", "path_3d.png", "errors.png", "forces.png"):
            assert (out / name / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", (name, figure)
        assert len(pd.read_csv(out / name / "results.csv")) == 31  # 0.3 s of 0.01 s steps and the start
    for trajectory in TRAJECTORIES:
        for suffix in ("", "_first_0.5s", "_errors"):
            assert (out / f"compare_{trajectory}{suffix}.png").stat().st_size > 10_000
    table = pd.read_csv(out / "comparison.csv")
    assert len(table) == 8 and set(table["controller"]) == {"NMPC", "PID"}
    assert table["max abs F (N)"].between(0, 20 + 1e-9).all()  # within the NMPC's and the PID's bounds
    assert "plotly" in (out / "report.html").read_text()
