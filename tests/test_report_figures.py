"""The reports' plots, written without plotly's validation, are figures plotly itself accepts."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import plotly.graph_objects as go
import pytest
from conftest import reference_scenario

from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.studies import report


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> pd.DataFrame:
    """0.3 s of the NMPC on the circle, every component native: tracking, forces and step times."""
    scenario = load_scenario(reference_scenario(tmp_path_factory.mktemp("figures"), "circle", "nmpc", fmu_dir))
    use_native_twins(scenario)
    return Master(scenario, progress=False).run(0.3)


def test_every_kind_of_report_plot_passes_plotly_s_validation(frame: pd.DataFrame) -> None:
    sweep = pd.DataFrame({"scenario": ["a", "a", "b"], "p": [2.0, 1.0, 1.0], "max_abs_force_N": [3.0, 2.0, 1.0]})
    plots = [
        report._errors_figure({"NMPC": frame, "again": frame}, "errors"),
        report._forces_figure(frame, "forces"),
        report._step_time_figure(frame, "step times"),
        *report._sweep_figures(sweep, ["p"]),
    ]
    template = report.template_data()
    for plot in plots:
        # go.Figure validates every property: an unknown name or a wrong value raises ValueError
        validated = go.Figure(report.laid_out(plot, template))
        assert len(validated.data) == len(plot["data"]) > 0
        assert validated.layout.title.text == plot["layout"]["title"]["text"]
    assert [len(p["data"]) for p in plots] == [4, 6, 2, 2]  # (the sweep: a trace per scenario)


def test_plotly_s_validation_would_catch_a_misnamed_property(frame: pd.DataFrame) -> None:
    plot = report._forces_figure(frame, "forces")
    plot["data"][0]["nmae"] = "F1"
    with pytest.raises(ValueError, match="nmae"):
        go.Figure(report.laid_out(plot, report.template_data()))
