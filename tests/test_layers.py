"""The code's layering, read from its imports (deferred ones too): no cycle, no package importing one above it."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[1] / "src"
LAYERS = (
    ("errors", "names", "files", "interrupts", "background_import"),
    ("model",),
    ("stewart_fmu", "trajectories", "feedforward", "signals", "control"),
    ("controllers",),
    ("fmu",),
    ("native",),
    ("make_fmus", "cosim"),
    ("sweep",),
    ("studies", "describe"),
    ("cli",),
)
"""docs/design.md's layers, bottom first: a part imports only its own layer and those below."""
RUNS_NO_ADAPTER = ("cosim", "sweep")
"""Parts that run FMUs from their files and so import nothing of the FMUs' own code."""
ADAPTER_PARTS = ("fmu", "native", "make_fmus")


def _imports() -> dict[str, set[str]]:
    """Every project module and the project modules it imports, anywhere in its code."""
    graph: dict[str, set[str]] = defaultdict(set)
    for path in (SOURCE / "stewart_fmu").rglob("*.py"):
        module = ".".join(path.relative_to(SOURCE).with_suffix("").parts).removesuffix(".__init__")
        graph[module]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "stewart_fmu":
                graph[module].add(node.module)
                graph[module].update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                graph[module].update(a.name for a in node.names if a.name.split(".")[0] == "stewart_fmu")
    return {m: {t for t in targets if t in graph and t != m} for m, targets in graph.items()}


def _part(module: str) -> str:
    """The package (or top-level module) a module belongs to: ``stewart_fmu.cosim.master`` -> ``cosim``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _layer(part: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if part in layer)


GRAPH = _imports()


def test_every_part_has_a_layer() -> None:
    assert {_part(m) for m in GRAPH} <= {p for layer in LAYERS for p in layer}


def test_no_module_imports_itself_round_a_cycle() -> None:
    # Tarjan's strongly connected components: any with two or more modules is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for target in GRAPH[module]:
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(GRAPH):
        if module not in index:
            visit(module)
    assert cycles == []


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_module_imports_a_layer_above_its_own(module: str) -> None:
    above = [t for t in GRAPH[module] if _layer(_part(t)) > _layer(_part(module))]
    assert above == [], f"{module} imports {above}"


def test_the_engines_and_sweeps_import_no_fmu_code() -> None:
    found = {
        m: sorted(t for t in targets if _part(t) in ADAPTER_PARTS)
        for m, targets in GRAPH.items()
        if _part(m) in RUNS_NO_ADAPTER
    }
    assert {m: t for m, t in found.items() if t} == {}


def test_a_command_that_runs_fmus_starts_without_casadi() -> None:
    # CasADi and the symbolic model are about 60 ms of every command's start (docs/benchmarks.md);
    # a run of built FMUs needs neither in the command's own process.
    code = "import sys, stewart_fmu.cli, stewart_fmu.cosim.run; print(sorted(m for m in sys.modules if 'casadi' in m))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=SOURCE)
    assert result.stdout.strip() == "[]", result.stdout
