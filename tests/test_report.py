"""report.html of a run, a comparison and a sweep, opened in a real headless browser (Chromium)."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import reference_scenario

from stewart_fmu.cli import main
from stewart_fmu.studies.report import comparison_report

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(CHROMIUM is None or DRIVER is None, reason="needs chromium and chromium-driver")


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def _rendered(browser, report: Path) -> tuple[int, list[int], list[dict]]:
    """The number of plots, the traces each drew, and the console's messages of loading ``report``."""
    browser.get_log("browser")  # (what came before)
    browser.get(report.resolve().as_uri())
    script = (
        "return Array.from(document.querySelectorAll('.plotly-graph-div'))"
        ".map(d => d.querySelectorAll('.main-svg g.trace').length)"
    )
    deadline = time.monotonic() + 30
    traces = browser.execute_script(script)
    while (not traces or 0 in traces) and time.monotonic() < deadline:
        time.sleep(0.2)
        traces = browser.execute_script(script)
    _self_contained(browser)
    return len(traces), traces, browser.get_log("browser")


def _self_contained(browser) -> None:
    """The page loaded nothing from elsewhere: no script by address, no resource fetched at all."""
    assert browser.execute_script("return document.querySelectorAll('script[src], link[href]').length") == 0
    assert browser.execute_script("return performance.getEntriesByType('resource').length") == 0


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    folder = tmp_path_factory.mktemp("report")
    scenario, out = reference_scenario(folder, "circle", "nmpc", fmu_dir), folder / "run"
    assert main(["run", str(scenario), "--stop-time", "0.5", "--no-progress", "--out", str(out)]) == 0
    return out


def test_a_run_s_report_renders_every_plot_without_an_error(browser, run_folder: Path) -> None:
    report = run_folder / "report.html"
    plots, traces, console = _rendered(browser, report)
    assert plots == 3 and traces == [2, 6, 2]  # errors (position, orientation), six forces, two step times
    assert not [entry for entry in console if entry["level"] == "SEVERE"], console
    metrics = json.loads((run_folder / "metrics.json").read_text())
    assert f"{metrics['max_abs_force_N']:.4g}" in report.read_text(encoding="utf-8")  # the metrics table


def test_a_comparison_s_report_renders_every_plot_without_an_error(browser, run_folder: Path, tmp_path: Path) -> None:
    frame = pd.read_csv(run_folder / "results.csv")
    table = pd.DataFrame({"trajectory": ["circle"], "controller": ["NMPC"], "rms (mm)": [0.005]})
    report = comparison_report(tmp_path, {"circle": {"NMPC": frame, "again": frame}}, table)
    plots, traces, console = _rendered(browser, report)
    assert plots == 3 and traces == [4, 6, 6]
    assert not [entry for entry in console if entry["level"] == "SEVERE"], console


def test_a_sweep_s_report_renders_every_plot_without_an_error(
    browser, tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    scenario = reference_scenario(tmp_path, "circle", "pid", fmu_dir)
    sweep = tmp_path / "sweep.toml"
    grid = '[grid]\n"platform.m_platform" = [1.5, 1.8]\n'
    sweep.write_text(f"[sweep]\nscenarios = [{json.dumps(str(scenario))}]\nstop_time = 1.2\n{grid}")
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    report = out / "report.html"
    plots, traces, console = _rendered(browser, report)
    assert plots == 2 and traces == [1, 1]  # RMS error and largest force against the mass, one scenario
    assert not [entry for entry in console if entry["level"] == "SEVERE"], console
