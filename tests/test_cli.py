"""The command line: the inverse-dynamics figure of trajectory II, and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stewart_fmu.cli import build_parser, main
from stewart_fmu.names import FORCE_NAMES, WRENCH_NAMES


def test_inverse_dynamics_writes_forces_of_trajectory_ii(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["inverse-dynamics", "circle_osc", "--out", str(tmp_path), "--duration", "2"]) == 0
    frame = pd.read_csv(tmp_path / "inverse_dynamics_circle_osc.csv")
    assert list(frame.columns) == ["time", *FORCE_NAMES]
    assert len(frame) == 201 and frame["time"].iloc[-1] == pytest.approx(2.0)
    forces = frame.drop(columns="time").to_numpy()
    assert np.all(np.abs(forces) < 20.0)  # the paper's bound holds for the feed-forward alone
    assert forces.std(axis=0).min() > 0.1  # and the forces vary along the trajectory
    assert (tmp_path / "inverse_dynamics_circle_osc.png").stat().st_size > 10_000


def test_unknown_trajectory_is_one_line_and_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["inverse-dynamics", "square", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == "error: trajectory = 'square' is unknown; allowed: circle, circle_osc, eight, eight_osc"


def test_hold_forces_file_has_fmpy_input_layout(tmp_path: Path) -> None:
    out = tmp_path / "forces.csv"
    assert main(["hold-forces", "--out", str(out), "--duration", "1"]) == 0
    frame = pd.read_csv(out)
    assert list(frame.columns) == ["time", *FORCE_NAMES, *WRENCH_NAMES]  # every input of the plant
    assert not frame[list(WRENCH_NAMES)].to_numpy().any()
    assert frame["F1"].mean() == pytest.approx(3.866, abs=0.05)


def test_omsimulator_engine_without_omsimulator_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STEWART_FMU_OMSIMULATOR", str(tmp_path / "no-such-OMSimulator"))
    scenario = Path(__file__).parents[1] / "scenarios" / "circle_pid"
    assert main(["run", str(scenario), "--engine", "omsimulator", "--out", str(tmp_path / "out")]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    needs = "error: the omsimulator engine needs OMSimulator: set STEWART_FMU_OMSIMULATOR or put it on the PATH"
    assert error == [needs]


def test_linearize_stays_an_alias_of_linearise() -> None:
    parser = build_parser()
    british, american = (
        parser.parse_args(["linearise", "--pose", *"0 0 0.5 0 0 0".split()]),
        parser.parse_args(["linearize", "--pose", *"0 0 0.5 0 0 0".split()]),
    )
    assert british.run is american.run and british.pose == american.pose


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--engine", "libcosim", "--algorithm", "gauss-seidel"], "--algorithm gauss-seidel: libcosim steps in jacobi"),
        (["--engine", "ecos", "--fmu", "platform=x.fmu"], "--fmu: ecos reads the FMUs the SSD names"),
    ],
)
def test_each_engine_refuses_what_it_cannot_do(
    tmp_path: Path, capsys: pytest.CaptureFixture, options: list[str], message: str
) -> None:
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "circle_pid"
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), *options]) == 1
    assert capsys.readouterr().err.strip().startswith(f"error: {message}")
