"""The NMPC's QPs as generated C with DAQP's own sources give what CasADi's DAQP plugin gives.

The QPs are those the Python NMPC solves in closed loops where its bounds are active: the force
change bound (the tracking QP) and a soft workspace bound (the full QP with slacks).
"""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.staged_qp import StagedQp
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.native import daqp
from stewart_fmu.native.daqp import DAQP_VERSION, DaqpUnavailableError, casadi_daqp_headers, check_headers, daqp_sources
from stewart_fmu.native.nmpc_qp import SolvedQp, compile_qps, record_qps


@pytest.fixture(scope="module")
def daqp_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if c_compiler() is None:
        pytest.skip("no C compiler here")
    cache = tmp_path_factory.mktemp("daqp_cache")
    try:
        daqp_sources(cache)
    except DaqpUnavailableError as error:
        pytest.skip(str(error))
    return cache


def test_the_fetched_sources_are_the_release_casadi_carries(daqp_cache: Path) -> None:
    sources = daqp_sources(daqp_cache)  # from the cache now
    shared = check_headers(sources.include / "daqp")
    assert {"api.h", "daqp.h", "types.h", "constants.h"} <= set(shared)
    assert {p.name for p in sources.sources} >= {"api.c", "daqp.c", "factorization.c"}
    assert sources.root.name == f"daqp-{DAQP_VERSION}"
    assert not [p for p in daqp_cache.iterdir() if p.name.startswith(".daqp-")]  # no staging folder left


def test_a_changed_header_is_refused(tmp_path: Path) -> None:
    headers = tmp_path / "daqp"
    headers.mkdir()
    for header in casadi_daqp_headers().glob("*.h"):
        (headers / header.name).write_bytes(header.read_bytes())
    (headers / "constants.h").write_text("#define DEFAULT_ITER_LIMIT 10\n")
    with pytest.raises(DaqpUnavailableError, match=r"constants\.h differ"):
        check_headers(headers)


def _archive(path: Path, names: list[str]) -> Path:
    with tarfile.open(path, "w:gz") as tar:
        for name in names:
            info = tarfile.TarInfo(name)
            info.size = 3
            tar.addfile(info, io.BytesIO(b"int"))
    return path


def test_only_the_c_sources_are_unpacked_and_the_entries_are_bounded(tmp_path: Path) -> None:
    names = ["d/csrc/src/api.c", "d/csrc/include/api.h", "d/setup.py", "d/csrc/src/../../evil.c", "/d/csrc/src/x.c"]
    daqp._unpack_c_sources(_archive(tmp_path / "a.tar.gz", names), tmp_path / "staged")
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file() and p.suffix != ".gz")
    assert written == ["staged/include/daqp/api.h", "staged/src/api.c"]
    many = _archive(tmp_path / "many.tar.gz", [f"d/csrc/src/f{i}.txt" for i in range(daqp.MAX_MEMBERS + 1)])
    with pytest.raises(DaqpUnavailableError, match="entries"):
        daqp._unpack_c_sources(many, tmp_path / "other")


def test_the_generated_qps_solve_the_nmpcs_qps_as_the_plugin_does(
    nmpc_functions: NmpcFunctions, daqp_cache: Path
) -> None:
    recorded: list[SolvedQp] = []
    staged: StagedQp | None = None
    for settings, steps in ((NmpcSettings(dF_max=1.0), 60), (NmpcSettings(x_max=0.03), 200)):
        controller = Nmpc(settings, functions=nmpc_functions)
        record_qps(controller, recorded)
        nmpc_closed_loop(controller, "circle", steps)
        staged = staged or controller.solver.qp
    library, message = compile_qps(staged, daqp_cache)
    assert library is not None, message
    solvers = {name: ca.external(name, str(library)) for name in ("nmpc_qp_range", "nmpc_qp_tracking", "nmpc_qp")}
    counts = {name: 0 for name in solvers}
    worst = 0.0
    for qp in recorded:
        got = np.asarray(solvers[qp.name].call(qp.data)["x"])
        assert np.all(np.isfinite(got)), qp.name
        worst = max(worst, float(np.abs(got - qp.x).max()))
        counts[qp.name] += 1
    assert min(counts.values()) >= 5, counts  # each QP was needed, more than once
    assert worst <= 1e-12, f"{worst:.3g} N apart"  # the same release: measured 0
