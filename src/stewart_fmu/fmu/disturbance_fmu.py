"""PythonFMU adapter of the external wrench (:mod:`stewart_fmu.signals.disturbance`).

Its outputs are the plant's wrench inputs, by the same names; its parameters are fixed
after initialization (the random profile's state starts from the seed).
"""

from __future__ import annotations

from typing import Any

from stewart_fmu.fmu.base import CoreSlave
from stewart_fmu.fmu.variables import DeclaredGroup, Variable, declared_variables, group
from stewart_fmu.names import WRENCH_NAMES, WRENCH_UNITS
from stewart_fmu.signals.disturbance import DisturbanceSettings, WrenchDisturbance


def _variables() -> list[Variable]:
    return [
        *group(WRENCH_NAMES, "output", WRENCH_UNITS, "External wrench component {name} on the platform centre"),
        *declared_variables(DisturbanceSettings, tunable=False),
    ]


class Disturbance(CoreSlave):
    """An external wrench on the platform: none, step, sine or band-limited random, per axis."""

    description = "External wrench on the Stewart platform's centre: step, sine or seeded band-limited random"
    VARIABLES = tuple(_variables())
    CORE_NAME = "disturbance"
    OUTPUTS_IN_INITIALIZATION = True

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.settings = DeclaredGroup(DisturbanceSettings, self.values)

    def _make_core(self) -> WrenchDisturbance:
        """Check the settings; the wrench starts at its value at the start time."""
        return WrenchDisturbance(self.settings.read(), self.start_time)

    def _publish_initial(self, core: WrenchDisturbance) -> None:
        self.values.update(zip(WRENCH_NAMES, (float(v) for v in core.wrench), strict=True))

    def _step_core(self, core: WrenchDisturbance, current_time: float, step_size: float) -> None:
        """The wrench at the end of the step."""
        core.step(current_time, step_size)
        self._publish_initial(core)
