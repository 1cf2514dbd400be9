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
# 1 s) but the number of hyperplanes and planes, which depends on the airframe's structure
# (4 N rows for the paper quadrotor, about N^6.5 for the hexacopters, about N^7.5 for the
# octocopter). It is estimated by building the table at a few small N (same T) and extrapolating
# the last two growth rates; up to SMALL_SUBSETS subsets the subset count itself bounds the work.
SMALL_SUBSETS = 4_000_000
# Refused beyond these unless allow_large (CLI: --allow-large): a table larger than this fraction
# of physical memory, or an enumeration estimated longer than TIME_LIMIT seconds.
MEMORY_FRACTION = 0.5
TIME_LIMIT = 300.0
# Calibration stops once two builds took >= 10 ms and the last this long, or after 0.5 s.
_CALIBRATION_SECONDS = 0.1
_CALIBRATION_STEPS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48)


# A build estimated longer than this is stated before it starts (`announce`). The estimate
# is often a few times off (the hexacopters at N = 8: about 15 s estimated, 0.6-1.4 s taken),
# so only builds that are surely long are announced.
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
    table's peak memory in bytes, seconds on `threads` cores, and how it was obtained."""

    steps: int
    rows: float
    bytes: float
    seconds: float
    basis: str
    time_exponent: float  # seconds grow as N^time_exponent near N

    def seconds_up_to_n(self) -> float:
        """Time of the enumerations for every N = 1 .. steps (`quadcap rho-convergence`)."""
        p, n = self.time_exponent, self.steps
        return self.seconds * sum((i / n) ** p for i in range(1, n + 1))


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


def estimate_enumeration(
    system: tuple[np.ndarray, ...], horizon: float, steps: int, threads: int = 0
) -> EnumerationEstimate:
    """Estimated rows, memory and time of the N-step enumeration of `system` = (A, B, B_f, f_min,
    f_max, G), from tables built at a few smaller N (docs/method.md §4.3)."""
    states, rotors = system[0].shape[0], system[2].shape[1]
    subsets = subset_count(states, rotors, steps)
    if subsets <= SMALL_SUBSETS:
        seconds = subsets / 2e7  # greedy enumeration: at most every subset, ~2e7 per second
        return EnumerationEstimate(
            steps,
            float(subsets),
            table_bytes(subsets, rotors, steps * rotors),
            seconds,
            "bound",
            float(states - 1),
        )
    points: list[tuple[int, int, float]] = []
    spent = 0.0
    for n in _CALIBRATION_STEPS:
        if n >= steps:
            break
        start = time.perf_counter()
        a, b, bf, lo, hi, g = system
        table = _core.FacetTable.recovery(a, b, bf, lo, hi, g, horizon, n, threads=threads)
        points.append((n, int(table.size), time.perf_counter() - start))
        spent += points[-1][2]
        timed = [p for p in points if p[2] >= 0.01]
        if (len(timed) >= 2 and points[-1][2] >= _CALIBRATION_SECONDS) or spent >= 0.5:
            break
    n_b, rows_b, sec_b = points[-1]
    # Growth exponents between the last two calibration points: rows at most as the generic
    # C(N m, n - 1) ~ N^(n - 1); time at least as the rows and at most 4 powers of N faster
    # (per row, the planes visited and their generators), or that bound when too few points
    # were timed.
    grown = [p for p in points if p[1] > 0]
    p_rows = float(states - 1)
    if len(grown) >= 2:
        (n_a, rows_a, _), (n_c, rows_c, _) = grown[-2], grown[-1]
        p_rows = min(max(math.log(rows_c / rows_a) / math.log(n_c / n_a), 1.0), states - 1.0)
    timed = [p for p in points if p[2] >= 0.01]
    p_time = p_rows + 4.0
    if len(timed) >= 2:
        (n_a, _, sec_a), (n_c, _, sec_c) = timed[-2], timed[-1]
        measured = math.log(sec_c / sec_a) / math.log(n_c / n_a)
        p_time = min(max(measured, p_rows), p_rows + 4.0)
    scale = steps / n_b
    rows = min(float(subsets), max(rows_b, 1) * scale**p_rows)
    seconds = max(sec_b, 1e-3) * scale**p_time
    basis = f"extrapolated from N = {', '.join(str(p[0]) for p in points)}"
    return EnumerationEstimate(
        steps, rows, table_bytes(rows, rotors, steps * rotors), seconds, basis, p_time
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
    """How to lift the limit: an option, the API's argument, nothing for a config key."""
    if name.startswith("--"):
        return ", or pass --allow-large to run it anyway"
    return ", or pass allow_large=True to run it anyway" if name == "N" else ""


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
    est = EnumerationEstimate(steps, float(table.size), 0.0, seconds, basis, 0.0)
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
    hs = [float(check_number(h, "--horizon", positive=True, maximum=MAX_HORIZON)) for h in horizons]
    n_max = int(
        check_number(max_steps, "--max-steps", integer=True, minimum=1, maximum=MAX_ZOH_STEPS)
    )
    system = recovery_system(airframe)
    states = system[0].shape[0]
    check_enumeration(
        system, max(hs), n_max, allow_large, "--max-steps", every_n=True, runs=len(hs)
    )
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
