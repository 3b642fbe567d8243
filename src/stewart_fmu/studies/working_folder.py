"""``stewart-fmu init DIR``: a working folder with everything the README's commands use.

The FMUs (built), the reference and robustness scenarios (written by the catalogue, as the
checkout's are), the sweep files and the sample inputs (shipped in the package as data): a
pip user gets the checkout's folders without the checkout.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path

from stewart_fmu.errors import StewartError
from stewart_fmu.files import write_text_atomically

PARTS = ("fmus", "scenarios", "sweeps", "examples")
"""The folders ``init`` makes; it refuses to write into one that is there already."""
DATA_FOLDERS = ("sweeps", "examples")
"""The package's data folders (``stewart_fmu/data/<name>``), copied as they are."""


def data_files(name: str) -> dict[str, str]:
    """The files of the package's data folder ``name``: file name -> text."""
    folder = resources.files("stewart_fmu") / "data" / name
    return {entry.name: entry.read_text(encoding="utf-8") for entry in folder.iterdir() if entry.is_file()}


def _refuse_existing(folder: Path) -> None:
    there = [part for part in PARTS if (folder / part).exists()]
    if there:
        raise StewartError(
            f"{folder / there[0]} exists; init writes {', '.join(PARTS)} into a folder that has none of them "
            "(build the FMUs alone with `stewart-fmu build-fmus --out DIR/fmus`)"
        )


def init_folder(folder: Path, build: Callable[[Path], None], say: Callable[[str], None] = print) -> list[Path]:
    """Make the working folder ``folder``: FMUs, scenarios, sweeps and examples.

    Parameters
    ----------
    folder : Path
        Created where missing; it must not hold any of :data:`PARTS`.
    build : callable
        Builds every FMU into the folder it is given (the ``build-fmus`` command's build).
    say : callable
        Where progress lines go.

    Returns
    -------
    list of Path
        The files written (the FMUs are listed by the build).

    Raises
    ------
    StewartError
        ``folder`` already holds one of :data:`PARTS`, or the build failed.

    """
    from stewart_fmu.studies.catalogue import write_scenarios
    from stewart_fmu.studies.robustness import write_robustness_scenarios

    folder = Path(folder)
    _refuse_existing(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in DATA_FOLDERS:
        for file_name, text in sorted(data_files(name).items()):
            target = folder / name / file_name
            target.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomically(target, text)
            written.append(target)
    scenarios = folder / "scenarios"
    written += write_scenarios(scenarios) + write_robustness_scenarios(scenarios)
    say(f"wrote {len(written)} files: scenarios, sweeps and examples in {folder}")
    build(folder / "fmus")
    return written
