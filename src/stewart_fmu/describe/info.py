"""``stewart-fmu info``: an FMU's variables or a scenario's wiring, as text, JSON or Markdown."""

from __future__ import annotations

import json
from pathlib import Path

from stewart_fmu.describe.render import fmu_markdown, fmu_text, scenario_text
from stewart_fmu.describe.scenario import summarize_scenario
from stewart_fmu.describe.variables import summarize_fmu
from stewart_fmu.errors import StewartError

FORMATS = ("text", "json", "markdown")


def info(target: Path, form: str = "text") -> str:
    """What ``target`` (an ``.fmu``, a scenario folder or an ``.ssp`` archive) holds, in ``form``.

    Raises
    ------
    StewartError
        ``target`` does not exist, is no FMU or scenario, or ``form`` is not one of :data:`FORMATS`.

    """
    if form not in FORMATS:
        raise StewartError(f"format {form!r}; allowed: {', '.join(FORMATS)}")
    target = Path(target)
    if not target.exists():
        raise StewartError(f"{target} does not exist; give an .fmu file, a scenario folder or an .ssp archive")
    if target.suffix == ".fmu" and target.is_file():
        summary = summarize_fmu(target)
        if form == "json":
            return json.dumps(summary.as_dict(), indent=2)
        return fmu_markdown(summary) if form == "markdown" else fmu_text(summary)
    from stewart_fmu.cosim.run import load_any_scenario

    scenario = summarize_scenario(load_any_scenario(target))
    if form == "json":
        return json.dumps(scenario.as_dict(), indent=2)
    if form == "markdown":
        return "```\n" + scenario_text(scenario) + "\n```"
    return scenario_text(scenario)
