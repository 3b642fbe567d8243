"""The master's Integer and Boolean connections, on a small PythonFMU built here (tests/fmus/counter.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pythonfmu import FmuBuilder

from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import SSD_FILE, ScenarioError, load_scenario

STEPS = 7
_KINDS = {"count": "Integer", "even": "Boolean", "n_in": "Integer", "flag_in": "Boolean"}


@pytest.fixture(scope="module")
def counter(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Counter.fmu: counts its steps (Integer, Boolean outputs), echoes an Integer and a Boolean input as Reals."""
    folder = tmp_path_factory.mktemp("counter")
    script = folder / "Counter.py"  # (PythonFMU names the FMU after its script's class)
    script.write_text((Path(__file__).parent / "fmus" / "counter.py").read_text())
    return Path(FmuBuilder.build_FMU(script, dest=folder))


def _scenario(folder: Path, fmu: Path, connections: list[tuple[str, str, str, str]]) -> Path:
    """Two counters, ``a`` and ``b``, and ``connections`` (start element, connector, end element, connector)."""

    def component(name: str) -> str:
        connectors = "".join(
            f'<ssd:Connector name="{variable}" kind="{"input" if variable.endswith("_in") else "output"}">'
            f"<ssc:{kind} /></ssd:Connector>"
            for variable, kind in {**_KINDS, "n_seen": "Real", "flag_seen": "Real"}.items()
        )
        return (
            f'<ssd:Component name="{name}" source="{fmu}" type="application/x-fmu-sharedlibrary">'
            f"<ssd:Connectors>{connectors}</ssd:Connectors></ssd:Component>"
        )

    wires = "".join(
        f'<ssd:Connection startElement="{a}" startConnector="{x}" endElement="{b}" endConnector="{y}" />'
        for a, x, b, y in connections
    )
    (folder / SSD_FILE).write_text(
        '<?xml version="1.0" encoding="UTF-8"?>'
        '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="counters">'
        f'<ssd:System name="counters"><ssd:Elements>{component("a")}{component("b")}</ssd:Elements>'
        f"<ssd:Connections>{wires}</ssd:Connections></ssd:System>"
        '<ssd:DefaultExperiment startTime="0" stopTime="1"><ssd:Annotations>'
        '<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
        '<osp:FixedStepAlgorithm baseStepSize="0.01" /></osp:Algorithm></ssc:Annotation>'
        "</ssd:Annotations></ssd:DefaultExperiment></ssd:SystemStructureDescription>"
    )
    return folder


CROSSED = [
    ("a", "count", "b", "n_in"),
    ("a", "even", "b", "flag_in"),
    ("b", "count", "a", "n_in"),
    ("b", "even", "a", "flag_in"),
]


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_integer_and_boolean_outputs_reach_the_inputs_they_are_wired_to(
    tmp_path: Path, counter: Path, order: str
) -> None:
    frame = Master(load_scenario(_scenario(tmp_path, counter, CROSSED)), order, progress=False).run(STEPS * 0.01)
    steps = np.arange(STEPS + 1)
    assert np.array_equal(frame["a.count"], steps) and np.array_equal(frame["b.even"], steps % 2 == 0)
    # b steps after a: in Gauss-Seidel order it reads a's outputs of this step, in Jacobi order the
    # last step's (at the first, the initial ones: count 0, even true); a always reads b's last ones.
    seen = steps[1:] - (0 if order == "gauss-seidel" else 1)
    assert np.array_equal(frame["b.n_seen"][1:], seen) and np.array_equal(frame["b.flag_seen"][1:], seen % 2 == 0)
    assert np.array_equal(frame["a.n_seen"][1:], steps[:-1])
    assert np.array_equal(frame["a.flag_seen"][1:], steps[:-1] % 2 == 0)


def test_a_connection_between_two_types_is_refused_with_one_line(tmp_path: Path, counter: Path) -> None:
    folder = _scenario(tmp_path, counter, [("a", "count", "b", "flag_in")])
    with pytest.raises(ScenarioError, match=r"a\.count -> b\.flag_in joins a Integer to a Boolean; allowed: two"):
        Master(load_scenario(folder), progress=False).run(0.01)
