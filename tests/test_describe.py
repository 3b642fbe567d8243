"""`stewart-fmu info` and the generated docs: what they list is what the FMUs and scenarios hold."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from conftest import reference_scenario
from fmpy import read_model_description

from stewart_fmu.cli import main
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.describe.docs import FMU_ORDER, refresh_contract, variables_document
from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import PlatformParameters

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_generated_docs_are_those_of_the_code_and_the_fmus(fmu_dir: Path) -> None:
    # `make docs` rewrites them; a declaration or an FMU variable changed without it fails here.
    contract = (DOCS / "contract.md").read_text(encoding="utf-8")
    assert refresh_contract(contract) == contract
    assert variables_document(fmu_dir) == (DOCS / "variables.md").read_text(encoding="utf-8")
    for name in PlatformParameters.names() + NmpcSettings.names():
        assert f"| `{name}` |" in contract, name


def test_an_unknown_generated_block_is_refused() -> None:
    with pytest.raises(ValueError, match="'geometry'"):
        refresh_contract("<!-- generated: geometry -->\n<!-- end generated -->")


@pytest.mark.parametrize("name", FMU_ORDER)
def test_info_json_lists_every_variable_of_the_fmu(fmu_dir: Path, name: str, capsys: pytest.CaptureFixture) -> None:
    fmu = fmu_dir / f"{name}.fmu"
    assert main(["info", str(fmu), "--json"]) == 0
    listed = {row["name"]: row for row in json.loads(capsys.readouterr().out)["variables"]}
    declared = read_model_description(str(fmu)).modelVariables
    assert list(listed) == [v.name for v in declared]
    for variable in declared:
        row = listed[variable.name]
        assert row["causality"] == variable.causality and row["type"] == variable.type
        assert row["description"] == variable.description and row["description"]


def test_info_gives_each_setting_the_range_the_nmpc_refuses_outside(
    fmu_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    assert main(["info", str(fmu_dir / "NMPC.fmu"), "--json"]) == 0
    listed = {row["name"]: row for row in json.loads(capsys.readouterr().out)["variables"]}
    for spec in dataclasses.fields(NmpcSettings):
        low, high = spec.metadata["low"], spec.metadata["high"]
        if math.isfinite(low) and math.isfinite(high):
            shown = [float(x) for x in listed[spec.name]["range"].strip("[]").split(",")]
            assert shown == [low, high], spec.name
            with pytest.raises(ParameterError, match=spec.name):  # outside is refused
                NmpcSettings(**{spec.name: type(spec.default)(high + max(1, abs(high)))})


def test_info_of_a_scenario_shows_its_components_bindings_and_wiring(
    tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    folder = reference_scenario(tmp_path, "circle_osc", "pid", fmu_dir)
    scenario = load_scenario(folder)
    assert main(["info", str(folder), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in shown["components"]] == [c.name for c in scenario.components]
    assert len(shown["connections"]) == len(scenario.connections) > 0
    bindings = {f"{c['name']}.{k}": v for c in shown["components"] for k, v in c["bindings"].items()}
    assert bindings["trajectory.trajectory"] == "circle_osc" and float(bindings["controller.kd"]) == 25.0
    assert (shown["step_size_s"], shown["stop_time_s"]) == (0.01, 20.0)
    assert main(["info", str(folder)]) == 0
    text = capsys.readouterr().out
    assert "trajectory.x_ref -> controller.x_ref" in text and "controller.kd" in text


@pytest.mark.parametrize("target", ["nowhere", "README.md"])
def test_info_of_what_is_no_fmu_or_scenario_is_one_line(target: str, capsys: pytest.CaptureFixture) -> None:
    path = Path(__file__).resolve().parents[1] / target
    assert main(["info", str(path)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("error: ")
