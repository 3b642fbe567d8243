"""Imports on a thread behind a run: done when the block ends, failures left to the caller's own import."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from stewart_fmu.background_import import SWITCH_INTERVAL_S, BackgroundImport


def test_the_modules_are_imported_when_the_block_ends_and_the_switch_interval_is_restored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "slow_module.py").write_text("import time\ntime.sleep(0.2)\nVALUE = 42\n")
    (tmp_path / "broken_module.py").write_text("raise ImportError('broken on purpose')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = sys.getswitchinterval()
    with BackgroundImport("broken_module", "slow_module"):
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL_S)  # (kept in microseconds)
        total = sum(range(100_000))  # the main thread goes on meanwhile
    assert total == 4_999_950_000
    assert sys.getswitchinterval() == before
    assert sys.modules["slow_module"].VALUE == 42  # after a failed one, the next was imported
    with pytest.raises(ImportError, match="broken on purpose"):
        importlib.import_module("broken_module")  # the caller's own import says why
    monkeypatch.delitem(sys.modules, "slow_module")


def test_a_run_leaves_a_study_worker_without_matplotlib() -> None:
    # A sweep's worker writes no figures: importing what it runs must not pull in matplotlib.
    code = textwrap.dedent(
        """
        import sys
        import stewart_fmu.sweep.task
        print("matplotlib" in sys.modules)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"
