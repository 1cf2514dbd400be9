"""Recovery-region degree of controllability rho_T and facet tables (docs/method.md 4.3-4.4).

rho_T is the toolbox-convention margin (docs/method.md §4.2) of the origin in the set of states that
piecewise-constant admissible inputs on N steps of T/N bring back to the origin at T. The
enumeration runs in C++ (`quadcap._core`) on every core with the GIL released; this module adds
the argument checks that need Python (types, the size and time guard) and the airframe helpers.

`FacetTable` precomputes, once per airframe and (T, N), everything the margin needs as a
function of rotor health k in [0, 1]^m; `table.margin(k)` then equals the direct recomputation
(`recovery_degree` with B_f diag(k)) for every k, zeros in k and outside points included.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcap import _core, interrupt
from quadcap.airframe import Airframe
from quadcap.config import DEFAULT_HORIZON, DEFAULT_STEPS, MAX_HORIZON, MAX_ZOH_STEPS
from quadcap.schema import ConfigError, check_number, memory_limit

FacetTable = _core.FacetTable

# The enumeration visits each hyperplane of the generators once (docs/method.md §4.3), so its cost
# is not the subset count C(N m, n - 1) (3.2e9 for the paper quadrotor at N = 20, done in about
# 1 s) but the prefixes it extends and the rows it collects, which depend on the airframe's
# structure (4 N rows for the paper quadrotor, about N^6 for the hexacopters, N^7.5 for the
# octocopter). estimate_enumeration builds the table at a few small N (same T), extrapolates
# those counts and times each phase of the build from its cost per unit of work measured there.
# A direct rho_T of at most SMALL_SUBSETS subsets is not estimated (it takes well under a second).
SMALL_SUBSETS = 4_000_000
# Refused beyond these unless allow_large: a table larger than this fraction of physical memory,
# or an enumeration estimated longer than TIME_LIMIT seconds.
MEMORY_FRACTION = 0.5
TIME_LIMIT = 300.0
# Calibration builds these N (below the target) while their predicted cost, in _NOMINAL seconds,
# adds up to at most _CALIBRATION_BUDGET (so that the points, and the estimated rows, do not
# depend on the machine's load), and stops after _CALIBRATION_WALL seconds in any case.
_CALIBRATION_STEPS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48)
_CALIBRATION_BUDGET = 0.5
_CALIBRATION_WALL = 2.0
# Seconds per unit of work of each phase of a table build (FacetTableBuild) on a 2-core machine
# with the build's threads to itself. Only the calibration's budget and the phases no
# calibration build timed use them; the estimate scales them by the speed measured there.
_NOMINAL = {"enumeration": 8e-9, "pieces": 1.5e-9, "candidates": 0.5e-9, "pairwise": 0.5e-9}
_SIMILAR = {
    "enumeration": ("pieces", "candidates", "pairwise"),
    "pieces": ("candidates", "pairwise", "enumeration"),
    "candidates": ("pairwise", "pieces", "enumeration"),
    "pairwise": ("candidates", "pieces", "enumeration"),
}
# A phase is timed only where it took this long and its nominal time is as long: one
# preemption may make a phase of a few ms several times as long.
_TIMEABLE = 0.01
# A collected row costs about as much as this many extended prefixes (its weights over all
# generators, and its memory): measured on the hexacopters (prefixes dominate) and the
# octocopter (rows dominate at N >= 5).
_ROW_WORK = 2.5
# facet_table.cpp's pruning: dominance only up to this many pieces (2 per row), the survivors'
# pairwise step only up to this many survivors.
_DOMINANCE_MAX_PIECES = 200_000
_PAIRWISE_MAX_SURVIVORS = 20_000


# A build estimated longer than this is stated before it starts (`announce`). The estimate is
# within 2x of the builds at N = 4..8 of the packaged airframes (benchmarks/bench_guard.py), but
# the machine's load can change between the calibration and the build.
NOTICE_SECONDS = 30.0
# announce's callback: (estimate, what is built) -> tick or None; tick(False) is called about
# every 50 ms while the enumeration runs, tick(True) once when it has ended.
Announcer = Callable[["EnumerationEstimate", str], "Callable[[bool], None] | None"]
_announcer: contextvars.ContextVar[Announcer | None] = contextvars.ContextVar(
    "quadcap_recovery_announcer", default=None
)


@contextlib.contextmanager
def announce(callback: Announcer) -> Iterator[None]:
    """Inside the block, every enumeration that was estimated first (check_enumeration) calls
    callback(estimate, what) before it starts; the function it returns (if any) is called about
    every 50 ms while the enumeration runs and once more when it ends (the CLI draws a bar
    against the estimated time)."""
    token = _announcer.set(callback)
    try:
        yield
    finally:
        _announcer.reset(token)


def _estimated_call(est: EnumerationEstimate | None, what: str, func: Any, *args: Any, **kw: Any):
    callback = _announcer.get()
    tick = callback(est, what) if callback is not None and est is not None else None
    if tick is None:
        return interrupt.call(func, *args, **kw)
    try:
        return interrupt.call(func, *args, on_poll=lambda: tick(False), **kw)
    finally:
        tick(True)


@dataclass(frozen=True)
class EnumerationEstimate:
    """Size and time of an N-step enumeration: rows (hyperplanes, the facet table's rows), the
    table's peak memory in bytes, seconds on `threads` cores, and how it was obtained;
    seconds_each holds the estimated seconds of N = 1 .. steps."""

    steps: int
    rows: float
    bytes: float
    seconds: float
    basis: str
    seconds_each: tuple[float, ...] = ()

    def seconds_up_to_n(self) -> float:
        """Time of the enumerations for every N = 1 .. steps (`quadcap rho-convergence`)."""
        return sum(self.seconds_each) if self.seconds_each else self.seconds


def _matrix(value: Any, name: str, ndim: int) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        text = repr(value)
        raise ConfigError(f"{name}: expected numbers, got {text[:40]}") from None
    if out.ndim != ndim:
        want = "a matrix" if ndim == 2 else "a vector"
        raise ConfigError(f"{name}: expected {want}, got an array of shape {out.shape}")
    return out


def _bounds(value: Any, name: str) -> float | np.ndarray:
    if np.ndim(value) == 0:
        return check_number(value, name)
    return _matrix(value, name, 1)


def subset_count(states: int, rotors: int, steps: int) -> int:
    """C(N m, n - 1): every subset of n - 1 generators (an upper bound on the rows)."""
    return math.comb(steps * rotors, states - 1)


def table_bytes(rows: float, rotors: int, generators: int) -> float:
    """Peak memory of a table build with `rows` rows: per row W, a, b (2 m + 1 doubles), the bit
    set of its generators and its rotor mask, held twice while the threads' parts are joined,
    plus the 2 x rows affine pieces of the clipped margin."""
    per_row = 8 * (2 * rotors + 1) + 8 * ((generators + 63) // 64) + 4
    return rows * (2 * per_row + 16 * (rotors + 1))


def physical_memory() -> float:
    """The memory the enumeration may plan on (`ulimit -v` included)."""
    return memory_limit()


@dataclass(frozen=True)
class _Build:
    """One calibration build: its N, the work counts of its table (FacetTableBuild), the wall
    seconds of each phase, and the wall seconds outside them (call, threads, generators)."""

    steps: int
    rows: int
    nodes: int
    sweeps: int
    survivors: int  # after the candidates' dominance; -1 where that step did not run
    seconds: dict[str, float]
    fixed: float


def _work(
    steps: int, rotors: int, rows: float, nodes: float, sweeps: float, survivors: float
) -> dict[str, float]:
    """Units of work of each phase of a table build (facet_table.cpp): extended prefixes and
    collected rows times the generators; the pieces' bounds, sweeps x m^2 per piece; the
    candidates' minima (corners and 256 samples) and dominance, m per piece and point; the
    survivors' pairwise dominance, m per pair. survivors < 0: no dominance step."""
    generators = steps * rotors
    pieces = 2.0 * rows
    work = {
        "enumeration": generators * (nodes + _ROW_WORK * rows),
        "pieces": pieces * (sweeps * rotors**2 + 64),
        "candidates": 0.0,
        "pairwise": 0.0,
    }
    if survivors >= 0 and 0 < pieces <= _DOMINANCE_MAX_PIECES:
        corners = 2**rotors if rotors <= 10 else 0
        work["candidates"] = pieces * (corners + 256) * rotors
        if survivors <= _PAIRWISE_MAX_SURVIVORS:
            work["pairwise"] = survivors**2 * rotors
    return work


def _nominal_seconds(work: dict[str, float]) -> float:
    return sum(_NOMINAL[phase] * units for phase, units in work.items())


def _grown(points: list[tuple[int, float]], steps: int, bound: Callable[[int], float]) -> float:
    """A count at `steps` from its values at smaller N (points, increasing N): a power of N
    through the last two nonzero values, growing at most as `bound` (the count of subsets
    that can hold it) from the last one; `bound` itself without a nonzero value."""
    nonzero = [(n, c) for n, c in points if c > 0 and n < steps]
    if not nonzero or bound(nonzero[-1][0]) <= 0:
        return float(bound(steps))
    n_b, c_b = nonzero[-1]
    exponent = math.log(bound(steps) / bound(n_b)) / math.log(steps / n_b)
    if len(nonzero) >= 2:
        n_a, c_a = nonzero[-2]
        exponent = min(max(math.log(c_b / c_a) / math.log(n_b / n_a), 0.0), exponent)
    return c_b * (steps / n_b) ** exponent


def _predicted(builds: list[_Build], steps: int, states: int, rotors: int) -> tuple[float, dict]:
    """(rows, work per phase) of the build at `steps`, extrapolated from the calibration's."""
    rows = _grown(
        [(b.steps, b.rows) for b in builds], steps, lambda n: subset_count(states, rotors, n)
    )
    nodes = _grown(
        [(b.steps, b.nodes) for b in builds],
        steps,
        lambda n: math.comb(n * rotors, max(states - 2, 0)),
    )
    pruned = [b for b in builds if 0 < 2 * b.rows <= _DOMINANCE_MAX_PIECES]
    share, sweeps = 1.0, 1.0
    if pruned:  # the share of pieces left for the pairwise step, as in the last pruned build
        last = pruned[-1]
        share = last.survivors / (2.0 * last.rows) if last.survivors >= 0 else -1.0
    with_rows = [b for b in builds if b.rows > 0]
    if with_rows:
        sweeps = float(max(with_rows[-1].sweeps, 1))
    survivors = share * 2.0 * rows if share >= 0 else -1.0
    return rows, _work(steps, rotors, rows, nodes, sweeps, survivors)


def _calibrate(
    system: tuple[np.ndarray, ...], horizon: float, steps: int, threads: int
) -> list[_Build]:
    """Tables built at the N of _CALIBRATION_STEPS below `steps`, while their predicted work fits
    in _CALIBRATION_BUDGET nominal seconds (and _CALIBRATION_WALL real ones)."""
    states, rotors = system[0].shape[0], system[2].shape[1]
    builds: list[_Build] = []
    budget = _CALIBRATION_BUDGET
    began = time.perf_counter()
    for n in _CALIBRATION_STEPS:
        if n >= steps:
            break
        if len(builds) >= 2 and _nominal_seconds(_predicted(builds, n, states, rotors)[1]) > budget:
            break
        a, b, bf, lo, hi, g = system
        start = time.perf_counter()
        table = _core.FacetTable.recovery(a, b, bf, lo, hi, g, horizon, n, threads=threads)
        wall = time.perf_counter() - start
        p = table.build_profile
        seconds = {
            "enumeration": p.enumeration,
            "pieces": p.bounds,
            "candidates": p.candidates,
            "pairwise": p.pairwise,
        }
        build = _Build(
            n, int(table.size), p.nodes, p.sweeps, p.survivors, seconds,
            max(wall - sum(seconds.values()), 0.0),
        )  # fmt: skip
        builds.append(build)
        budget -= _nominal_seconds(_work(n, rotors, build.rows, p.nodes, p.sweeps, p.survivors))
        if time.perf_counter() - began > _CALIBRATION_WALL:
            break
    return builds


def _unit_costs(builds: list[_Build], rotors: int) -> dict[str, float]:
    """Seconds per unit of work of each phase: the median over the last three calibration builds
    in which it took long enough to time (one preemption can double a build's time); a phase no
    build timed gets its nominal cost scaled by the speed measured on the most similar phase
    that was timed (the two dominance steps for each other)."""
    measured: dict[str, float] = {}
    for phase in _NOMINAL:
        costs = []
        for b in builds:
            units = _work(b.steps, rotors, b.rows, b.nodes, b.sweeps, b.survivors)[phase]
            if min(b.seconds[phase], units * _NOMINAL[phase]) >= _TIMEABLE:
                costs.append(b.seconds[phase] / units)
        if costs:
            measured[phase] = float(np.median(costs[-3:]))
    out: dict[str, float] = {}
    for phase, cost in _NOMINAL.items():
        similar = [p for p in _SIMILAR[phase] if p in measured]
        speed = measured[similar[0]] / _NOMINAL[similar[0]] if similar else 1.0
        out[phase] = measured.get(phase, speed * cost)
    return out


def estimate_enumeration(
    system: tuple[np.ndarray, ...], horizon: float, steps: int, threads: int = 0
) -> EnumerationEstimate:
    """Estimated rows, memory and time of the N-step enumeration of `system` = (A, B, B_f, f_min,
    f_max, G), from tables built at a few smaller N (docs/method.md §4.3): the rows and the
    extended prefixes grow as a power of N through the last two builds (at most as the subsets
    that hold them), and each phase of the build takes its measured cost per unit of work."""
    states, rotors = system[0].shape[0], system[2].shape[1]
    builds = _calibrate(system, horizon, steps, threads)
    costs = _unit_costs(builds, rotors)
    fixed = min((b.fixed for b in builds), default=0.0)
    measured = {b.steps: fixed + sum(b.seconds.values()) for b in builds}

    def seconds_at(n: int) -> float:
        if n in measured:
            return measured[n]
        work = _predicted([b for b in builds if b.steps < n], n, states, rotors)[1]
        return fixed + sum(costs[phase] * units for phase, units in work.items())

    rows = _predicted(builds, steps, states, rotors)[0]
    each = tuple(seconds_at(n) for n in range(1, steps + 1))
    basis = f"extrapolated from N = {', '.join(str(b.steps) for b in builds)}"
    if not builds:
        basis = "the subset count"
    return EnumerationEstimate(
        steps, rows, table_bytes(rows, rotors, steps * rotors), each[-1], basis, each
    )


def check_enumeration(
    system: tuple[np.ndarray, ...],
    horizon: float,
    steps: int,
    allow_large: bool,
    name: str = "N",
    threads: int = 0,
    every_n: bool = False,
    runs: int = 1,
) -> EnumerationEstimate | None:
    """ConfigError (one line naming N and the estimated size) when the N-step enumeration would
    not fit in memory (MEMORY_FRACTION of it) or time (TIME_LIMIT; with every_n, the time of
    N = 1 .. steps; times `runs`, for several horizons), unless allow_large."""
    if allow_large:
        return None
    est = estimate_enumeration(system, horizon, steps, threads)
    memory = MEMORY_FRACTION * physical_memory()
    seconds = runs * (est.seconds_up_to_n() if every_n else est.seconds)
    if est.bytes > memory or seconds > TIME_LIMIT:
        cores = threads if threads > 0 else os.cpu_count()
        what = f"N = 1 .. {steps} take" if every_n else f"{steps} steps take"
        if runs > 1:
            what = f"N = 1 .. {steps} at {runs} horizons take"
        raise ConfigError(
            f"{name}: {steps} steps give a facet table of about {est.rows:.3g} rows "
            f"({est.bytes / 1e9:.3g} GB); {what} about {duration_text(seconds)} on {cores} cores "
            f"(limits {memory / 1e9:.3g} GB and {duration_text(TIME_LIMIT)}, T = {horizon:g} s); "
            f"use a smaller N{_override(name)}"
        )
    return est


def _override(name: str) -> str:
    """How to lift the limit: `allow_large` for an argument, nothing for a config key."""
    return "" if "." in name else ", or pass `allow_large` to run it anyway"


def duration_text(seconds: float) -> str:
    """A duration for a message: seconds, minutes or hours."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.3g} h"


def _check_horizon(horizon: Any, steps: Any) -> tuple[float, int]:
    t = check_number(horizon, "T", positive=True, maximum=MAX_HORIZON)
    n = check_number(steps, "N", integer=True, minimum=1, maximum=MAX_ZOH_STEPS)
    return t, int(n)


def recovery_degree(
    A: Any,  # noqa: N803 - the field's names
    B: Any,  # noqa: N803
    B_f: Any,  # noqa: N803
    f_min: Any,
    f_max: Any,
    G: Any,  # noqa: N803
    T: Any,  # noqa: N803
    N: Any,  # noqa: N803
    *,
    threads: int = 0,
    allow_large: bool = False,
) -> float:
    """rho_T of x' = A x + B (B_f f - G), f in [f_min, f_max], with N zero-order-hold steps of
    T/N: the toolbox-convention margin of the origin in the recoverable set (positive inside, as
    `quadcap.acai`). f_min / f_max are scalars or one value per rotor (column of B_f).
    threads <= 0 uses every core. Refuses an enumeration that would not fit in memory or time
    (check_enumeration) unless allow_large."""
    t, n = _check_horizon(T, N)
    a, b, bf = _matrix(A, "A", 2), _matrix(B, "B", 2), _matrix(B_f, "B_f", 2)
    g = _matrix(G, "G", 1)
    lo, hi = _bounds(f_min, "f_min"), _bounds(f_max, "f_max")
    est = None
    if not allow_large and subset_count(a.shape[0], bf.shape[1], n) > SMALL_SUBSETS:
        # The shapes and values are checked (by the C++ core) before the estimate builds tables.
        _core.recovery_degree(a, b, bf, lo, hi, g, t, 1, threads=1)
        system = (a, b, bf, *_per_rotor(lo, hi, bf.shape[1]), g)
        est = check_enumeration(system, t, n, allow_large, threads=threads)
    value = _estimated_call(
        est, "rho_T's enumeration", _core.recovery_degree, a, b, bf, lo, hi, g, t, n,
        threads=threads,
    )  # fmt: skip
    return float(value)


def _per_rotor(lo: Any, hi: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    return np.broadcast_to(lo, (m,)).astype(float), np.broadcast_to(hi, (m,)).astype(float)


def recovery_system(
    airframe: Airframe,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, B_f, f_min, f_max, G) of the airframe's hover linearisation (docs/method.md §3)."""
    a, b = airframe.hover_linearisation()
    return a, b, airframe.B_f, airframe.f_min, airframe.f_max, airframe.hover_point


def airframe_recovery_degree(
    airframe: Airframe,
    horizon: float = DEFAULT_HORIZON,
    steps: int = DEFAULT_STEPS,
    *,
    threads: int = 0,
    allow_large: bool = False,
) -> float:
    """rho_T of the airframe at hover (its efficiencies applied)."""
    return recovery_degree(
        *recovery_system(airframe), horizon, steps, threads=threads, allow_large=allow_large
    )


def recovery_table(
    airframe: Airframe,
    horizon: float = DEFAULT_HORIZON,
    steps: int = DEFAULT_STEPS,
    *,
    threads: int = 0,
    allow_large: bool = False,
    name: str = "N",
) -> Any:
    """FacetTable of rho_T(k) for the airframe (k scales each rotor's column of B_f). Refuses,
    before any work, a table that would not fit in memory or time (check_enumeration) unless
    allow_large."""
    t, n = _check_horizon(horizon, steps)
    system = recovery_system(airframe)
    est = check_enumeration(system, t, n, allow_large, name, threads)
    return _estimated_call(
        est, "rho_T's facet table", FacetTable.recovery, *system, t, n, threads=threads,
        max_rows=2**62,
    )  # fmt: skip


def clipped_margins(table: Any, k: np.ndarray, steps: int, what: str) -> np.ndarray:
    """table.clipped_margins(k) (max(margin, 0) at each row of k), interruptible; a long
    evaluation, timed on its first rows, is announced like a long enumeration (`announce`)."""
    probe = min(len(k), 16)
    start = time.perf_counter()
    head = np.asarray(interrupt.call(table.clipped_margins, k[:probe]))
    rest = k[probe:]
    if not len(rest):
        return head
    seconds = (time.perf_counter() - start) / probe * len(rest)
    basis = f"timed on {probe} of {len(k):,} points"
    est = EnumerationEstimate(steps, float(table.size), 0.0, seconds, basis)
    tail = np.asarray(_estimated_call(est, what, table.clipped_margins, rest))
    return np.concatenate([head, tail])


def acai_table(airframe: Airframe) -> Any:
    """FacetTable of ACAI(k) for the airframe."""
    return FacetTable.acai(airframe.B_f, airframe.f_min, airframe.f_max, airframe.hover_point)


@functools.lru_cache(maxsize=8)
def facet_table(airframe: Airframe, measure: str, horizon: float, steps: int) -> Any:
    """The airframe's facet table for `measure` ("acai" or "recovery", with T and N), built once
    per process: the simulation's exact margin and the cluster workers share it."""
    if measure == "acai":
        return acai_table(airframe)
    return recovery_table(airframe, horizon, steps, name="assessment.N")


def convergence(
    airframe: Airframe,
    horizons: tuple[float, ...],
    max_steps: int,
    *,
    allow_large: bool = False,
    progress: Any = None,
) -> list[dict[str, Any]]:
    """rho_T of the healthy airframe for N = 1 .. max_steps at each horizon, with the time and
    the subset count of each and the change relative to N = max_steps. The largest N's
    enumeration is estimated (check_enumeration) before anything is computed; progress(1) is
    called after each value."""
    hs = [float(check_number(h, "horizons", positive=True, maximum=MAX_HORIZON)) for h in horizons]
    n_max = int(
        check_number(max_steps, "max_steps", integer=True, minimum=1, maximum=MAX_ZOH_STEPS)
    )
    system = recovery_system(airframe)
    states = system[0].shape[0]
    check_enumeration(system, max(hs), n_max, allow_large, "max_steps", every_n=True, runs=len(hs))
    rows = []
    for h in hs:
        for n in range(1, n_max + 1):
            start = time.perf_counter()
            rho = airframe_recovery_degree(airframe, h, n, allow_large=True)
            rows.append(
                {
                    "T": h,
                    "N": n,
                    "rho": rho,
                    "seconds": time.perf_counter() - start,
                    "subsets": subset_count(states, airframe.rotor_count, n),
                }
            )
            if progress is not None:
                progress(1)
    for r in rows:
        last = next(x["rho"] for x in rows if x["T"] == r["T"] and x["N"] == n_max)
        r["relative_to_max_N"] = r["rho"] / last - 1.0 if last > 0 else float("nan")
    return rows
