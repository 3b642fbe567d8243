"""`--set COMPONENT.VARIABLE=VALUE` in run, compare, sweep and robustness: bound as an SSD binding is."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import reference_scenario

from stewart_fmu.cli import main
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario


@pytest.fixture(scope="module")
def circle_pid(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    return reference_scenario(tmp_path_factory.mktemp("overrides"), "circle", "pid", fmu_dir)


def test_a_set_value_runs_as_the_same_value_bound_in_the_scenario(
    circle_pid: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "set"
    command = ["run", str(circle_pid), "--stop-time", "0.5", "--no-progress", "--out", str(out)]
    assert main([*command, "--set", "platform.m_platform=1.8", "--set", "controller.kd=40"]) == 0
    got = pd.read_csv(out / "results.csv")
    scenario = load_scenario(circle_pid)
    scenario.component("platform").bind("m_platform", 1.8)
    scenario.component("controller").bind("kd", 40.0)
    bound = Master(scenario, progress=False).run(0.5)
    assert list(got.columns) == list(bound.columns)
    assert np.array_equal(got.to_numpy(), bound.to_numpy())  # (results.csv writes numbers exactly)
    plain = Master(load_scenario(circle_pid), progress=False).run(0.5)
    assert np.abs(plain["platform.x"] - got["platform.x"]).max() > 1e-6  # the values took effect


@pytest.mark.parametrize(
    ("setting", "words"),
    [
        ("controller.kd=abc", ["controller.kd=abc", "Real"]),
        ("controller.kdd=1", ["no parameter 'kdd'", "kd"]),
        ("plant.m_platform=2", ["no component 'plant'", "platform"]),
        ("controller.kd=-5", ["kd = -5", "allowed range"]),
        ("kd=3", ["COMPONENT.VARIABLE=VALUE"]),
        ("controller.saturate=maybe", ["true or false"]),
        ("controller.kd=inf", ["finite"]),
        ("controller.x_ref=1", ["no parameter 'x_ref'"]),  # an input is no parameter
    ],
)
def test_a_bad_setting_is_one_line_and_exit_1(
    circle_pid: Path, tmp_path: Path, capsys: pytest.CaptureFixture, setting: str, words: list[str]
) -> None:
    command = ["run", str(circle_pid), "--stop-time", "0.1", "--no-progress", "--out", str(tmp_path / "bad")]
    assert main([*command, "--set", setting]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("error: ")
    for word in words:
        assert word in error[0], (word, error[0])


def test_a_sweep_binds_a_set_value_in_every_run_and_refuses_one_it_varies(
    circle_pid: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    sweep = tmp_path / "sweep.toml"
    grid = '[grid]\n"platform.m_platform" = [1.5, 1.8]\n'
    sweep.write_text(f"[sweep]\nscenarios = [{json.dumps(str(circle_pid))}]\nstop_time = 0.3\n{grid}")
    out = tmp_path / "out"
    options = ["--out", str(out), "--workers", "1", "--no-progress", "--set", "controller.kd=40"]
    assert main(["sweep", str(sweep), *options]) == 0
    rows = pd.read_csv(out / "runs.csv")
    assert len(rows) == 2 and (rows["controller.kd"] == 40.0).all()
    assert json.loads((out / "sweep.json").read_text())["set"] == {"controller.kd": "40"}
    capsys.readouterr()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o2"), "--set", "platform.m_platform=2"]) == 1
    assert "the sweep varies it" in capsys.readouterr().err
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o3"), "--set", "controller.kd=x"]) == 1
    assert "controller.kd=x" in capsys.readouterr().err


def test_the_nmpc_keeps_a_bound_set_from_the_command_line_and_the_plot_reads_it(tmp_path: Path, fmu_dir: Path) -> None:
    from stewart_fmu.cosim.run import force_bounds
    from stewart_fmu.studies.robustness import robustness_xml

    folder = reference_scenario(tmp_path, "circle", "nmpc", fmu_dir)
    out = tmp_path / "out"
    command = ["run", str(folder), "--stop-time", "0.3", "--no-progress", "--out", str(out)]
    assert main([*command, "--set", "controller.F_max=12"]) == 0
    forces = pd.read_csv(out / "results.csv")[[f"platform.F{i}" for i in range(1, 7)]].to_numpy()
    assert forces.max() <= 12 + 1e-6 and forces.max() > 11.9 and forces.min() < -19.9  # the circle's start needs both
    scenario = load_scenario(folder)
    assert force_bounds(scenario) == (-20.0, 20.0)
    scenario.component("controller").bind("F_max", 12.0)
    assert force_bounds(scenario) == (-20.0, 12.0)
    pid = reference_scenario(tmp_path, "circle", "pid", fmu_dir)
    assert force_bounds(load_scenario(pid)) is None  # the paper's PID is unbounded
    (pid / SSD_FILE).write_text(robustness_xml("circle_push_pid", fmu_folder=str(fmu_dir)))
    assert force_bounds(load_scenario(pid)) == (-20.0, 20.0)  # saturated at F_limit
