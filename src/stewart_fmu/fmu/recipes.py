"""Every FMU the project builds with PythonFMU, one row each: its identifier, its adapter, its place in a scenario.

The build (:mod:`stewart_fmu.fmu.build`), the carried code and the scenario catalogue read
this table. A new FMU is its core, its adapter (a :class:`~stewart_fmu.fmu.base.CoreSlave` in
``stewart_fmu/fmu/``) and a row here; a controller's row comes from
:data:`~stewart_fmu.controllers.CONTROLLERS`, which also says what its scenarios wire.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from stewart_fmu.controllers import CONTROLLERS
from stewart_fmu.names import CONTROLLER, DISTURBANCE, PLATFORM, SENSORS, TRAJECTORY

FMU_DIR = Path(__file__).resolve().parent
"""The adapters' folder."""


@dataclass(frozen=True)
class FmuRecipe:
    """One FMU.

    Attributes
    ----------
    model_identifier : str
        Its model identifier, its adapter class's name and its file stem (``fmus/<id>.fmu``).
    module : str
        The adapter's module, whose class PythonFMU exports.
    component : str
        The component name the project's scenarios give it.
    role : str
        ``"plant"``, ``"reference"``, ``"signal"`` (between the others: disturbance, sensors)
        or ``"controller"``.

    """

    model_identifier: str
    module: str
    component: str
    role: str

    @property
    def script(self) -> Path:
        """The adapter's source file (PythonFMU's script)."""
        return FMU_DIR / f"{self.module.rsplit('.', 1)[-1]}.py"

    def adapter(self) -> type:
        """The adapter class (named as the model identifier), imported now."""
        return getattr(importlib.import_module(self.module), self.model_identifier)


RECIPES: dict[str, FmuRecipe] = {
    recipe.model_identifier: recipe
    for recipe in (
        FmuRecipe("StewartPlatform", "stewart_fmu.fmu.stewart_platform_fmu", PLATFORM, "plant"),
        FmuRecipe("Trajectory", "stewart_fmu.fmu.trajectory_fmu", TRAJECTORY, "reference"),
        FmuRecipe("Disturbance", "stewart_fmu.fmu.disturbance_fmu", DISTURBANCE, "signal"),
        FmuRecipe("Sensors", "stewart_fmu.fmu.sensors_fmu", SENSORS, "signal"),
        *(
            FmuRecipe(kind.model_identifier, f"stewart_fmu.fmu.{kind.adapter}", CONTROLLER, "controller")
            for kind in CONTROLLERS.values()
        ),
    )
}
