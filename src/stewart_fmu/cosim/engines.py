"""The co-simulation engines a scenario runs in, by name (each engine's rules are in its own module)."""

from __future__ import annotations

from stewart_fmu.cosim import ecos_engine, libcosim_engine, master, omsimulator_engine
from stewart_fmu.cosim.run_options import Engine
from stewart_fmu.cosim.ssp import ScenarioError

ENGINES: dict[str, Engine] = {
    engine.name: engine
    for engine in (master.ENGINE, libcosim_engine.ENGINE, ecos_engine.ENGINE, omsimulator_engine.ENGINE)
}
"""The project's master, libcosim, ecos and OMSimulator."""


def engine(name: str) -> Engine:
    """The engine called ``name`` (ScenarioError naming the ones there are)."""
    if name not in ENGINES:
        raise ScenarioError(f"engine = {name!r} is unknown; allowed: {', '.join(ENGINES)}")
    return ENGINES[name]
