"""The NMPC's real-time iteration as compiled C (``nmpc_rti.c``), and a solver of the Python NMPC that runs it.

The C is the twin of :mod:`~stewart_fmu.control.shooting` and
:mod:`~stewart_fmu.control.staged_qp`: CasADi's generated C of the prediction model's functions,
DAQP's C API for the QPs (its sources, :mod:`stewart_fmu.native.daqp`), and hand-written glue
between them. :class:`NativeRealTimeIteration` is a drop-in solver of
:class:`~stewart_fmu.control.nmpc.Nmpc` whose shooting and QP are that C, so the rest of the
controller (the estimator, the delay search, the first step's iteration) stays the Python
controller's: what the native NMPC FMU's core is checked against, step by step.
"""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import numpy as np

from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import COST_TERMS, FORCES, NmpcProblem, StageMap
from stewart_fmu.control.rti import RealTimeIteration
from stewart_fmu.control.shooting import next_fresh
from stewart_fmu.control.staged_qp import QpAnswer
from stewart_fmu.model.compiled import CACHE_DIR, CompileError, c_compiler, compile_cached, compile_object, generate_c
from stewart_fmu.native.avx_copy import HEADER as AVX_HEADER
from stewart_fmu.native.avx_copy import compiled_avx_copy, write_avx_copy
from stewart_fmu.native.c_arrays import DOUBLES, c_array, pointer
from stewart_fmu.native.daqp import DAQP_VERSION, daqp_sources

HERE = Path(__file__).parent
RTI_SOURCES = tuple(
    f"{stem}.{suffix}"
    for stem in ("nmpc_rti", "nmpc_estimate", "nmpc_search", "nmpc_linalg", "nmpc_controller")
    for suffix in "hc"
)
"""The hand-written C, beside this module: the real-time iteration, the estimator and terminal weight,
the delay search and Anderson mixing, the linear algebra they share, and the controller around them."""
RTI_FUNCTIONS = (
    "stage",
    "exact_stage",
    "interval",
    "legs",
    "hold",
    "lq_matrix",
    "lq_vector",
    "lq_forward",
    "model_vector",
)
"""The :class:`NmpcFunctions` fields the C calls (as ``nmpc_<field>``)."""
MESSAGE_SIZE = 256


def _check_dense(functions: NmpcFunctions) -> None:
    """The C reads every entry of the outputs of the functions it calls: they must be dense."""
    for field in RTI_FUNCTIONS:
        function = getattr(functions, field)
        if not all(function.sparsity_out(i).is_dense() for i in range(function.n_out())):
            raise ValueError(f"{function.name()} has a sparse output; the C reads dense ones")


def generate_rti_sources(functions: NmpcFunctions, folder: Path) -> tuple[Path, list[Path]]:
    """Write the real-time iteration's C into ``folder``: generated functions (and their AVX copy), the glue's C files.

    The generated C is that of every NMPC function (:meth:`NmpcFunctions.all`), the same file
    the NMPC FMU's library compiles, so the two share one object.
    """
    _check_dense(functions)
    generated = generate_c(functions.all(), folder, LIBRARY_NAME, header=True)
    for name in (*RTI_SOURCES, AVX_HEADER):
        (folder / name).write_text((HERE / name).read_text())
    write_avx_copy(generated, "nmpc_")  # (every function is named nmpc_<field>)
    return generated, [folder / name for name in RTI_SOURCES if name.endswith(".c")]


def compile_rti(cache_dir: Path = CACHE_DIR, functions: NmpcFunctions | None = None) -> Path:
    """The real-time iteration as a shared library in ``cache_dir`` (compiled once per content).

    ``functions``: symbolic ones to generate C from (built when omitted; loaded ones cannot be).
    The generated functions and their AVX copy are the objects the NMPC FMU's library is made of
    (-O1 and -O2); the glue and DAQP are compiled at -O3 (DAQP runs half as fast at -O1:
    docs/benchmarks.md).

    Raises
    ------
    CompileError
        No C compiler, or it failed.
    DaqpUnavailableError
        DAQP's sources cannot be had here.

    """
    compiler = c_compiler()
    if compiler is None:
        raise CompileError("no C compiler (gcc) found")
    daqp = daqp_sources(cache_dir)
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_rti_") as temp:
        generated, (glue, *more) = generate_rti_sources(functions or NmpcFunctions.build(), Path(temp))
        model = compile_object(compiler, generated, cache_dir)
        model_avx = compiled_avx_copy(compiler, generated, cache_dir)  # (the NMPC FMU's object too)
        # (the glue includes the generated header from its own folder: no temporary path in the
        # flags, which are part of the cache key)
        flags = ["-O3", "-shared", "-fPIC", *(f"-I{folder}" for folder in daqp.include_folders)]
        library, _ = compile_cached(
            compiler,
            flags,
            glue,
            cache_dir,
            f"nmpc_rti_daqp{DAQP_VERSION.replace('.', '_')}",
            ".so",
            also=[*more, *daqp.sources, model, model_avx],
            headers=[
                *(c.with_suffix(".h") for c in (glue, *more, generated)),
                generated.with_name(AVX_HEADER),
                *sorted(daqp.include_folders[1].glob("*.h")),
            ],
        )
    return library


# -- the C structures (nmpc_rti.h) ---------------------------------------------------------------
class _Map(ctypes.Structure):
    _fields_ = [("size", ctypes.c_int), ("c_x", DOUBLES), ("c_u", DOUBLES), ("c_v", DOUBLES)]


class _CostTerm(ctypes.Structure):
    _fields_ = [("map", _Map), ("weight", DOUBLES), ("tracks", ctypes.c_int)]


class _Bound(ctypes.Structure):
    _fields_ = [
        ("legs", ctypes.c_int),
        ("force_range", ctypes.c_int),
        ("map", _Map),
        ("lower", DOUBLES),
        ("upper", DOUBLES),
        ("slack_weight", DOUBLES),
    ]


class CProblem(ctypes.Structure):
    """``RtiProblem`` of nmpc_rti.h: the declaration with its numbers, as the C reads it."""

    _fields_ = [
        ("horizon", ctypes.c_int),
        ("sample_time", ctypes.c_double),
        ("n_params", ctypes.c_int),
        ("params", DOUBLES),
        ("n_terms", ctypes.c_int),
        ("terms", ctypes.POINTER(_CostTerm)),
        ("n_bounds", ctypes.c_int),
        ("bounds", ctypes.POINTER(_Bound)),
    ]


_STEP_FIELDS = (
    "x0",
    "plan",
    "states",
    "ends",
    "lengths",
    "leg_jacobians",
    "values",
    "gains",
    "inverses",
    "model_a",
    "model_b",
    "terminal",
    "previous_force",
    "bias",
    "target",
    "hold",
)


class _Step(ctypes.Structure):
    _fields_ = [*((name, DOUBLES) for name in _STEP_FIELDS), ("full_qp_first", ctypes.c_int)]  # (0: staged)


def _bind(library: ctypes.CDLL) -> ctypes.CDLL:
    pointer, integers = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int)
    library.rti_new.restype = pointer
    library.rti_new.argtypes = [ctypes.POINTER(CProblem), ctypes.c_char_p, ctypes.c_size_t]
    library.rti_free.argtypes = [pointer]
    library.rti_use_avx.argtypes = [pointer, ctypes.c_int]
    library.rti_linearise.argtypes = [pointer, ctypes.c_int, integers, *[DOUBLES] * 3, ctypes.c_int, *[DOUBLES] * 3]
    library.rti_ends.argtypes = [pointer, ctypes.c_int, integers, *[DOUBLES] * 4]
    library.rti_legs.argtypes = [pointer, *[DOUBLES] * 3]
    library.rti_hold.argtypes = [pointer, *[DOUBLES] * 4]
    library.rti_rollout.argtypes = [pointer, *[DOUBLES] * 4]
    library.rti_riccati_matrices.argtypes = [pointer, *[DOUBLES] * 6]
    library.rti_solve.argtypes = [
        pointer,
        ctypes.POINTER(_Step),
        DOUBLES,
        DOUBLES,
        integers,
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    return library


class Declared:
    """A problem as the C reads it (:attr:`problem`), with the arrays it points into kept alive.

    Parameters
    ----------
    problem : NmpcProblem
        The declaration with its numbers (only :data:`COST_TERMS`: the compiled Riccati stages are theirs).

    Raises
    ------
    ValueError
        A declaration the C cannot take.

    """

    def __init__(self, problem: NmpcProblem) -> None:
        if problem.cost_terms != COST_TERMS:
            raise ValueError("the native real-time iteration takes the declared cost terms only (COST_TERMS)")
        self._keep: list[np.ndarray] = []
        terms = (_CostTerm * len(problem.cost_terms))()
        for slot, term, weight in zip(terms, problem.cost_terms, problem.term_weights, strict=True):
            slot.map = self._map(term.quantity)
            slot.weight = self.held(weight)
            slot.tracks = int(term.tracks)
        bounds = (_Bound * len(problem.bounds))()
        for slot, bound in zip(bounds, problem.bounds, strict=True):
            lower, upper = problem.limits(bound)
            slot.legs = int(bound.quantity is None)
            slot.force_range = int(bound.quantity == FORCES and not bound.soft)
            if bound.quantity is not None:
                slot.map = self._map(bound.quantity)
            slot.lower, slot.upper = self.held(lower), self.held(upper)
            slot.slack_weight = self.held(problem.values(bound.slack_weight)) if bound.soft else DOUBLES()
        self._structures = (terms, bounds)
        self.problem = CProblem(
            problem.horizon,
            problem.settings.sample_time,
            problem.p.size,
            self.held(problem.p),
            len(terms),
            terms,
            len(bounds),
            bounds,
        )

    def held(self, values: np.ndarray) -> DOUBLES:
        """A pointer to a copy of ``values`` that lives as long as this object."""
        array = c_array(values)
        self._keep.append(array)
        return pointer(array)

    def _map(self, quantity: StageMap) -> _Map:
        return _Map(quantity.size, self.held(quantity.c_x), self.held(quantity.c_u), self.held(quantity.c_v))


class NativeRti:
    """The C real-time iteration for one problem, called on numpy arrays laid out as the Python controller's.

    Parameters
    ----------
    library : Path
        From :func:`compile_rti`.
    problem : NmpcProblem
        The declaration with its numbers (only :data:`COST_TERMS`: the compiled Riccati stages are theirs).

    Raises
    ------
    ValueError
        A declaration the C cannot take, or no memory for its horizon.

    """

    def __init__(self, library: Path, problem: NmpcProblem) -> None:
        declared = Declared(problem)  # (the C copies what it needs)
        self.library = _bind(ctypes.CDLL(str(library)))
        self.problem = problem
        self.n = problem.horizon
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        self._solver = self.library.rti_new(ctypes.byref(declared.problem), message, MESSAGE_SIZE)
        if not self._solver:
            raise ValueError(message.value.decode() or "the native real-time iteration could not be made")
        self._forces = np.zeros(6 * self.n)
        self._predicted = np.zeros((self.n, 12))

    def __del__(self) -> None:
        solver, self._solver = getattr(self, "_solver", None), None
        if solver:
            self.library.rti_free(solver)

    @property
    def solver(self) -> int:
        """The C solver's address (for the other C functions of the library that take it)."""
        return self._solver

    def use_avx(self, avx: bool) -> bool:
        """Call the generated functions' AVX copy (where there is one, as the solver starts) or the portable ones.

        Returns whether the AVX copy is called now: False where it was not built or the
        processor has no AVX. Both give the same bits.
        """
        return bool(self.library.rti_use_avx(self._solver, int(avx)))

    @staticmethod
    def _indices(which: np.ndarray) -> ctypes.Array:
        return (ctypes.c_int * which.size)(*(int(j) for j in which))

    def linearise(
        self, intervals: ShootingIntervals, memory: NmpcMemory, which: np.ndarray, exact: bool, disturbance: np.ndarray
    ) -> None:
        """End states and fresh models of the intervals ``which`` (into ``intervals.ends`` and the memory's models)."""
        self.library.rti_linearise(
            self._solver,
            which.size,
            self._indices(which),
            pointer(intervals.states),
            pointer(intervals.plan),
            pointer(disturbance),
            int(exact),
            pointer(intervals.ends),
            pointer(memory.model_a),
            pointer(memory.model_b),
        )

    def ends(self, intervals: ShootingIntervals, which: np.ndarray, disturbance: np.ndarray) -> None:
        """End states alone of the intervals ``which``."""
        self.library.rti_ends(
            self._solver,
            which.size,
            self._indices(which),
            pointer(intervals.states),
            pointer(intervals.plan),
            pointer(disturbance),
            pointer(intervals.ends),
        )

    def legs(self, node_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Leg lengths (N, 6) and Jacobians (N, 6, 6) at the node states (N, 12)."""
        lengths, jacobians = np.empty((self.n, 6)), np.empty((self.n, 6, 6))
        states = c_array(node_states)
        self.library.rti_legs(self._solver, pointer(states), pointer(lengths), pointer(jacobians))
        return lengths, jacobians

    def hold(self, pose: np.ndarray, rate: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """The leg forces (6, N) that give ``acceleration`` at ``pose`` and ``rate`` (6 each: m and rad, and rates)."""
        force = np.empty(6)
        arrays = [c_array(values) for values in (pose, rate, acceleration)]
        self.library.rti_hold(self._solver, *(pointer(a) for a in arrays), pointer(force))
        return force

    def rollout(self, x0: np.ndarray, plan: np.ndarray, disturbance: np.ndarray) -> np.ndarray:
        """The states (N, 12) of the intervals from ``x0`` under ``plan`` (N, 6)."""
        states = np.empty((self.n, 12))
        x0, plan = c_array(x0), c_array(plan)
        self.library.rti_rollout(self._solver, pointer(x0), pointer(plan), pointer(disturbance), pointer(states))
        return states

    def riccati_matrices(
        self, terminal: np.ndarray, a_rest: np.ndarray, b_rest: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Riccati equation over stages 1..N-1: ``W``, ``K``, ``H_inv`` laid out as the Python solver's."""
        blocks = self.n - 1
        values, gains, inverses = np.empty((18, 18 * blocks)), np.empty((6, 18 * blocks)), np.empty((6, 6 * blocks))
        terminal, a_rest, b_rest = (c_array(m) for m in (terminal, a_rest, b_rest))
        self.library.rti_riccati_matrices(
            self._solver, *(pointer(m) for m in (terminal, a_rest, b_rest, values, gains, inverses))
        )
        return values, gains, inverses

    def solve(self, arrays: dict[str, np.ndarray | None]) -> tuple[QpAnswer, int]:
        """The staged QP on the step's arrays (:data:`_STEP_FIELDS`): the answer and the stage that gave it."""
        held = {name: c_array(arrays.get(name)) for name in _STEP_FIELDS}
        step = _Step(*(pointer(held[name]) for name in _STEP_FIELDS))
        stage = ctypes.c_int(0)
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        failed = self.library.rti_solve(
            self._solver,
            ctypes.byref(step),
            pointer(self._forces),
            pointer(self._predicted),
            ctypes.byref(stage),
            message,
            MESSAGE_SIZE,
        )
        if failed:
            return QpAnswer(None, None, message.value.decode()), stage.value
        return QpAnswer(self._forces.copy(), self._predicted.copy()), stage.value


class NativeShooting:
    """:class:`~stewart_fmu.control.shooting.Shooting`'s methods on the C real-time iteration."""

    def __init__(self, native: NativeRti, problem: NmpcProblem) -> None:
        self.native = native
        self.problem = problem
        self.fresh = min(problem.settings.relinearise, problem.horizon)

    def points(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`Shooting.points`."""
        if memory.plan is None:
            plan = np.clip(hold, *self.problem.force_range)
            return plan, np.vstack([x0[None, :], self.native.rollout(x0, plan, memory.disturbance)])
        plan = np.vstack([memory.plan[1:], memory.plan[-1:]])
        return plan, np.vstack([x0[None, :], memory.states[2:], memory.states[-1:]])

    def at_points(self, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """As :meth:`Shooting.at_points`."""
        plan, states = c_array(plan), c_array(states)
        lengths, jacobians = self.native.legs(states[1:])
        return ShootingIntervals(plan, states, np.full((self.problem.horizon, 12), np.nan), lengths, jacobians)

    def linearise_all(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """As :meth:`Shooting.linearise_all`."""
        return self.linearise_every(memory, *self.points(memory, x0, hold))

    def linearise_every(
        self, memory: NmpcMemory, plan: np.ndarray, states: np.ndarray, exact: bool = False
    ) -> ShootingIntervals:
        """As :meth:`Shooting.linearise_every`."""
        n = self.problem.horizon
        memory.model_a, memory.model_b = np.empty((n, 12, 12)), np.empty((n, 12, 6))
        intervals = self.at_points(plan, states)
        self.native.linearise(intervals, memory, np.arange(n), exact, memory.disturbance)
        return intervals

    def linearise_next(self, memory: NmpcMemory, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """As :meth:`Shooting.linearise_next`."""
        intervals = self.at_points(plan, states)
        fresh, kept = next_fresh(memory, self.fresh, self.problem.horizon)
        self.native.linearise(intervals, memory, fresh, False, memory.disturbance)
        if kept.size:
            self.native.ends(intervals, kept, memory.disturbance)
        return intervals


class NativeStagedQp:
    """:class:`~stewart_fmu.control.staged_qp.StagedQp`'s methods on the C real-time iteration."""

    def __init__(self, native: NativeRti, problem: NmpcProblem) -> None:
        self.native = native
        self.problem = problem
        self.stages: list[int] = []
        """Which stage answered each QP solved (1 unbounded, 2 tracking QP, 3 full QP)."""

    def riccati_matrices(
        self, terminal: np.ndarray, a_rest: np.ndarray, b_rest: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`StagedQp.riccati_matrices`."""
        return self.native.riccati_matrices(terminal, a_rest, b_rest)

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """As :meth:`StagedQp.solve`."""
        riccati = intervals.riccati or (None, None, None)
        answer, stage = self.native.solve(
            {
                "x0": x0,
                "plan": intervals.plan,
                "states": intervals.states,
                "ends": intervals.ends,
                "lengths": intervals.lengths,
                "leg_jacobians": intervals.leg_jacobians,
                "values": riccati[0],
                "gains": riccati[1],
                "inverses": riccati[2],
                "model_a": memory.model_a,
                "model_b": memory.model_b,
                "terminal": memory.terminal_weight,
                "previous_force": memory.previous_force,
                "bias": memory.bias,
                "target": target,
                "hold": hold,
            }
        )
        self.stages.append(stage)
        return answer


class NativeRealTimeIteration(RealTimeIteration):
    """The real-time iteration with its shooting and QP in C: a solver for :class:`~stewart_fmu.control.nmpc.Nmpc`.

    Parameters
    ----------
    functions : NmpcFunctions
        The prediction model's functions (unused: the C has its own, generated from the model).
    problem : NmpcProblem
        Weights, bounds, horizon and the model's parameters.
    cache_dir : Path
        Where the compiled library is kept.
    avx : bool
        Whether the C calls the generated functions' AVX copy where there is one (the default, as
        the FMU does) or the portable ones: the same bits either way.

    """

    def __init__(
        self, functions: NmpcFunctions, problem: NmpcProblem, cache_dir: Path = CACHE_DIR, avx: bool = True
    ) -> None:
        self._library = compile_rti(cache_dir)
        self._avx = avx
        self._make(problem)

    def _make(self, problem: NmpcProblem) -> None:
        native = NativeRti(self._library, problem)
        self.uses_avx = native.use_avx(self._avx)
        """Whether the C calls the AVX copy of the generated functions."""
        self.shooting = NativeShooting(native, problem)
        self.qp = NativeStagedQp(native, problem)

    @property
    def problem(self) -> NmpcProblem:
        """The problem solved (new model parameters remake the C solver with them)."""
        return self.qp.problem

    @problem.setter
    def problem(self, problem: NmpcProblem) -> None:
        self._make(problem)
