"""The robustness scenarios through the built FMUs and the master, and `stewart-fmu robustness`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stewart_fmu.cli import main
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.run import RESULTS_FILE, run_scenario_folder
from stewart_fmu.cosim.run_options import RunOptions
from stewart_fmu.cosim.ssp import SSD_FILE, load_scenario
from stewart_fmu.names import CONTROLLER, FORCE_NAMES
from stewart_fmu.studies.catalogue import LoopSpec, scenario_xml, system_xml
from stewart_fmu.studies.robustness import CASES, FOLDER, ROBUST_CONTROLLERS, robustness_names, robustness_xml
from stewart_fmu.sweep.runner import KEPT

REPO = Path(__file__).resolve().parents[1]


def _write(folder: Path, name: str, text: str) -> Path:
    (folder / name).mkdir(parents=True, exist_ok=True)
    (folder / name / SSD_FILE).write_text(text)
    return folder / name


def _robustness(folder: Path, fmu_dir: Path, name: str) -> Path:
    return _write(folder, name, robustness_xml(name, fmu_folder=str(fmu_dir)))


def test_committed_robustness_scenarios_are_what_the_generator_writes() -> None:
    committed = sorted(path.name for path in (REPO / "scenarios" / FOLDER).iterdir())
    assert committed == sorted(robustness_names())
    assert len(committed) == 4 * len(CASES) * len(ROBUST_CONTROLLERS)
    for name in committed:
        assert (REPO / "scenarios" / FOLDER / name / SSD_FILE).read_text() == robustness_xml(name), name
        load_scenario(REPO / "scenarios" / FOLDER / name)  # a valid SSP 1.0 system


def test_the_jacobi_case_names_its_step_order_and_the_others_do_not() -> None:
    assert load_scenario(REPO / "scenarios" / FOLDER / "circle_jacobi_nmpc").algorithm == "jacobi"
    assert load_scenario(REPO / "scenarios" / FOLDER / "circle_push_nmpc").algorithm is None
    assert load_scenario(REPO / "scenarios" / "circle_nmpc").algorithm is None


def test_leg_encoders_only_give_the_same_loop_as_the_measured_pose(tmp_path: Path, fmu_dir: Path) -> None:
    legs = Master(load_scenario(_robustness(tmp_path, fmu_dir, "circle_osc_legs_nmpc")), progress=False).run(1.0)
    pose = Master(
        load_scenario(_write(tmp_path, "circle_osc_nmpc", scenario_xml("circle_osc", "nmpc", str(fmu_dir)))),
        progress=False,
    ).run(1.0)
    forces = [f"platform.{name}" for name in FORCE_NAMES]
    # Forward kinematics recovers the pose to 1e-12 m: the same forces but for rounding.
    assert np.abs(legs[forces].to_numpy() - pose[forces].to_numpy()).max() < 1e-6
    assert np.abs(pose[forces].to_numpy()).max() > 1.0


def test_a_fixed_delay_that_the_run_contradicts_is_warned_about_after_it(tmp_path: Path, fmu_dir: Path) -> None:
    fixed = LoopSpec("circle", "nmpc", parameters={CONTROLLER: {"input_delay": 0}})
    folder = _write(tmp_path, "fixed", system_xml("circle_nmpc", [fixed], str(fmu_dir), 1.0))
    warnings: list[str] = []
    _, metrics = run_scenario_folder(folder, tmp_path / "out", RunOptions(1.0, "jacobi", False, warnings.append))
    assert len(warnings) == 1 and "input_delay = 0" in warnings[0] and "loop delay of 1 sample" in warnings[0]
    assert metrics["warnings"] == warnings and metrics["loop_delay_samples"] == 0
    # Left to find it, the NMPC finds Jacobi's one sample at once, and nothing is said.
    folder = _write(tmp_path, "found", scenario_xml("circle", "nmpc", str(fmu_dir)))
    quiet: list[str] = []
    _, metrics = run_scenario_folder(folder, tmp_path / "quiet", RunOptions(1.0, "jacobi", False, quiet.append))
    assert quiet == [] and "warnings" not in metrics
    assert metrics["loop_delay_samples"] == 1 and metrics["loop_delay_switches"] == 0


def test_robustness_command_runs_the_push_case_and_writes_the_table(tmp_path: Path, fmu_dir: Path, capsys) -> None:
    scenarios = tmp_path / "scenarios"
    for controller in ROBUST_CONTROLLERS:
        _robustness(scenarios / FOLDER, fmu_dir, f"circle_push_{controller}")
    out = tmp_path / "robustness"
    argv = ["robustness", "--scenarios", str(scenarios), "--out", str(out), "--trajectory", "circle"]
    assert main([*argv, "--case", "push", "--stop-time", "8", "--workers", "2", "--no-progress"]) == 0
    table = pd.read_csv(out / "robustness.csv")
    assert list(table["controller"]) == [kind.label for kind in ROBUST_CONTROLLERS.values()]
    nmpc, paper = table.iloc[0], table.iloc[2]
    recovery = next(column for column in table.columns if column.startswith("recovery"))
    assert 0.0 < nmpc[recovery] < 0.25  # the push is felt and recovered from within 0.25 s
    assert paper["steady error, last 2 s (mm)"] > 0.1  # the paper's bias leaves an offset under a force
    assert nmpc["delay switches"] == 0
    assert nmpc["steady error, last 2 s (mm)"] < 0.03
    assert nmpc["max |F| (N)"] <= 20.0
    assert (out / "robustness.png").stat().st_size > 10_000
    assert (out / "robustness_push.png").stat().st_size > 10_000
    assert "robustness.md" in capsys.readouterr().out
    # Every run's results are kept, its own figures only on request (--run-figures).
    kept = sorted((out / KEPT).iterdir())
    assert len(kept) == len(ROBUST_CONTROLLERS)
    for run in kept:
        assert len(pd.read_csv(run / RESULTS_FILE)) == 801 and (run / "metrics.json").is_file()
        assert not list(run.glob("*.png"))


def test_robustness_command_refuses_an_unknown_case_in_one_line(tmp_path: Path, capsys) -> None:
    assert main(["robustness", "--case", "earthquake", "--out", str(tmp_path / "out")]) != 0
    error = capsys.readouterr().err.strip()
    assert "earthquake" in error and "payload" in error and len(error.splitlines()) == 1
    assert main(["robustness", "--controller", "lqr", "--out", str(tmp_path / "out")]) != 0
    error = capsys.readouterr().err.strip()
    assert "lqr" in error and "paper" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_the_study_runs_only_the_controllers_asked_for(tmp_path: Path, fmu_dir: Path) -> None:
    from stewart_fmu.studies.robustness_report import robustness_sweep

    scenarios = tmp_path / "scenarios"
    for controller in ROBUST_CONTROLLERS:
        _robustness(scenarios / FOLDER, fmu_dir, f"circle_push_{controller}")
    sweep = robustness_sweep(scenarios, None, ["circle"], ["push"], ["pid", "nmpc"])
    assert sorted(Path(run.scenario).name for run in sweep.runs) == ["circle_push_nmpc", "circle_push_pid"]
    everything = robustness_sweep(scenarios, None, ["circle"], ["push"])
    assert len(everything.runs) == len(ROBUST_CONTROLLERS)


ROBUSTNESS_TARGETS = {
    "payload": 5e-5,
    "noise": 3e-5,
    "sine": 5e-5,
    "jacobi": 1.25e-5,
    "delay2": 1.25e-5,
    "combined": 5e-4,
}
"""RMS position error after 1 s (m) on circle_osc: the issue's targets (1.25 x the 10 um of the nominal case);
for all at once (payload, encoder noise with differenced rates, Jacobi order behind the Sensors: a loop delay
of 2 to find), within half a millimetre over these 3 s (it left the stroke within a second before)."""
LOOP_DELAYS = {"jacobi": 1, "delay2": 2, "combined": 2}
"""The loop delay each case has (the others: none)."""


@pytest.mark.parametrize("case", list(ROBUSTNESS_TARGETS))
def test_nmpc_meets_its_robustness_target_through_the_fmus(tmp_path: Path, fmu_dir: Path, case: str) -> None:
    scenario = load_scenario(_robustness(tmp_path, fmu_dir, f"circle_osc_{case}_nmpc"))
    frame = Master(scenario, scenario.algorithm or "gauss-seidel", progress=False).run(3.0)
    from stewart_fmu.cosim.metrics import compute_metrics

    metrics = compute_metrics(frame)
    bound = ROBUSTNESS_TARGETS[case]
    assert metrics["loop_delay_switches"] <= (1 if case in ("delay2", "combined") else 0)
    assert metrics["loop_delay_samples"] == LOOP_DELAYS.get(case, 0)
    assert metrics["rms_position_error_after_1s_m"] < bound
    assert metrics["max_abs_force_N"] <= 20.0
    assert json.dumps(metrics)  # plain data


def test_the_combined_case_keeps_the_delay_it_confirmed_through_a_long_run(tmp_path: Path, fmu_dir: Path) -> None:
    # Before, a wrong switch to 3 samples at 9.24 s lost the platform at 9.48 s: the 30 % heavier
    # platform answers later, which the next larger delay's predictions fitted better for over a second.
    scenario = load_scenario(_robustness(tmp_path, fmu_dir, "eight_osc_combined_nmpc"))
    frame = Master(scenario, scenario.algorithm or "gauss-seidel", progress=False).run(10.5)
    from stewart_fmu.cosim.metrics import compute_metrics

    metrics = compute_metrics(frame)
    assert frame["time"].iloc[-1] >= 10.5 - 1e-9  # no leg left its stroke
    assert metrics["loop_delay_samples"] == 2 and metrics["loop_delay_switches"] <= 1
    assert metrics["rms_position_error_after_1s_m"] < ROBUSTNESS_TARGETS["combined"]


def test_the_robustness_figure_says_which_runs_ended_before_their_rms_after_1_s(tmp_path: Path) -> None:
    # Runs shorter than 1 s have no RMS after 1 s (None in the table): they are named at the
    # axis' foot, as failed runs are, where they used to crash the plot.
    from stewart_fmu.studies.robustness_figures import plot_robustness
    from stewart_fmu.studies.robustness_report import _COLUMNS

    rms = _COLUMNS[0][1]
    table = pd.DataFrame(
        [
            {"trajectory": "circle", "case": "push", "controller": "NMPC", "run": "completed", rms: None},
            {"trajectory": "circle", "case": "push", "controller": "PID", "run": "completed", rms: 12.0},
            {"trajectory": "circle", "case": "sine", "controller": "PID", "run": "failed at 0.30 s", rms: None},
        ]
    )
    path = plot_robustness(table, tmp_path / "robustness.png", _COLUMNS[0][1])
    assert path.is_file() and path.stat().st_size > 10_000
