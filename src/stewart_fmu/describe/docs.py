"""The generated parts of ``docs/``: parameter tables from the declarations, variable tables from the FMUs.

``docs/contract.md`` is prose with generated blocks between ``<!-- generated: NAME -->`` and
``<!-- end generated -->``; ``docs/variables.md`` is generated whole from the built FMUs. A
test regenerates both and fails when the committed files differ (``make docs`` rewrites them).

Usage: ``python -m stewart_fmu.describe.docs FMU_FOLDER DOCS_FOLDER``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

from stewart_fmu.describe.render import fmu_markdown, markdown_table
from stewart_fmu.describe.variables import summarize_fmu
from stewart_fmu.files import write_text_atomically
from stewart_fmu.model.parameters import range_text

FMU_ORDER = (
    "StewartPlatform",
    "StewartPlatformNative",
    "StewartPlatformNative3",
    "Trajectory",
    "NMPC",
    "PID",
    "Disturbance",
    "Sensors",
)
"""The FMUs of ``docs/variables.md``, in the order a reader meets them."""
_BLOCK = re.compile(r"(<!-- generated: (\w+) -->\n)(.*?)(<!-- end generated -->)", re.DOTALL)


def _range(metadata: dict) -> str:
    """The field's allowed range, or nothing for one that has none (a Boolean)."""
    if "low" not in metadata or (math.isinf(metadata["low"]) and math.isinf(metadata["high"])):
        return ""
    return range_text(metadata)


def _default(value: object) -> str:
    return str(value).lower() if isinstance(value, bool) else f"{value:g}" if isinstance(value, float) else str(value)


def declaration_table(declared: type) -> str:
    """A Markdown table of a dataclass declared with ``declare``: name, default, unit, range, description."""
    defaults = declared()
    rows = [
        (
            f"`{spec.name}`",
            _default(getattr(defaults, spec.name)),
            spec.metadata.get("unit", ""),
            _range(spec.metadata),
            spec.metadata.get("description", ""),
        )
        for spec in dataclasses.fields(declared)
    ]
    return markdown_table(("parameter", "default", "unit", "allowed", "description"), rows)


def _blocks() -> dict[str, Callable[[], str]]:
    from stewart_fmu.control.nmpc_settings import NmpcSettings
    from stewart_fmu.control.pid import PidSettings
    from stewart_fmu.model.parameters import PlatformParameters
    from stewart_fmu.signals.disturbance import DisturbanceSettings
    from stewart_fmu.signals.sensors import SensorSettings

    return {
        "platform_parameters": lambda: declaration_table(PlatformParameters),
        "nmpc_settings": lambda: declaration_table(NmpcSettings),
        "pid_settings": lambda: declaration_table(PidSettings),
        "disturbance_settings": lambda: declaration_table(DisturbanceSettings),
        "sensor_settings": lambda: declaration_table(SensorSettings),
    }


def refresh_contract(text: str) -> str:
    """``text`` with every generated block rewritten from the declarations.

    Raises
    ------
    ValueError
        A block names no known table.

    """
    blocks = _blocks()

    def replace(match: re.Match) -> str:
        name = match.group(2)
        if name not in blocks:
            raise ValueError(f"generated block {name!r}; known: {', '.join(blocks)}")
        return f"{match.group(1)}{blocks[name]()}\n{match.group(4)}"

    return _BLOCK.sub(replace, text)


def variables_document(fmu_folder: Path) -> str:
    """``docs/variables.md``: every FMU's variables, from the FMUs in ``fmu_folder``."""
    parts = [
        "# The FMUs' variables",
        "",
        "Generated from the built FMUs' `modelDescription.xml` (`make docs`); `stewart-fmu info FMU`",
        "prints the same tables. Units are SI, angles of joints in degrees; a range is what the",
        "FMU accepts (a value outside it is refused with fmi2Error naming the variable).",
        "",
    ]
    for name in FMU_ORDER:
        parts.append(fmu_markdown(summarize_fmu(Path(fmu_folder) / f"{name}.fmu"), heading="##"))
    return "\n".join(parts).rstrip() + "\n"


def main(argv: list[str]) -> int:
    """Rewrite ``docs/contract.md``'s generated blocks and ``docs/variables.md``."""
    fmu_folder, docs = Path(argv[0]), Path(argv[1])
    contract = docs / "contract.md"
    write_text_atomically(contract, refresh_contract(contract.read_text(encoding="utf-8")))
    write_text_atomically(docs / "variables.md", variables_document(fmu_folder))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
