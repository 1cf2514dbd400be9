"""The controller coefficient epsilon (docs/method.md §6.2; paper section 3.4, eq. 28).

For the healthy airframe and one hover controller, S initial errors e0 = x0 - x_ref are drawn
with norm uniform in [0, rho] and a direction uniform on the unit sphere of the 8-D state; the
norm is taken in raw state units (rad, m, rad/s, m/s), as the paper does. Each trial runs the
noise-free nonlinear closed loop (the scenario's dt, RK4, clipped allocation, the controller
seeing the true state) for the horizon T (default 0.8 s) and succeeds when
||e(T)|| <= tolerance * rho (default tolerance 0.1) without crossing the attitude limit.
epsilon = successes / S, with a Wilson score interval.

rho is the recovery-region degree rho_T of the healthy airframe (docs/method.md §4.3) with
the same T and N = 8 steps unless the config or the `rho` argument gives a number: the paper's
ball of states that some admissible input brings back to the origin in T.

Trial i's random numbers depend on (seed, i) only (C++ `TrialRandom`), so the trials can be cut
into any chunks and run on any number of threads, locally or on a Dask cluster
(`scheduler=ADDRESS`, optional extra `quadcap[dask]`), with bit-identical results.

Data flow: config -> `TrialProblem` (plain data, picklable for Dask) -> `_core.EpsilonSpec`
(its actuation from `quadcap.specs`) ->
C++ batches (GIL released) -> arrays -> summary / HDF5.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcap import _core, interrupt, recovery
from quadcap.airframe import Airframe
from quadcap.cluster import CONNECT_TIMEOUT, check_local, cluster_threads, connect
from quadcap.config import CONTROLLERS, MAX_RHO, Config, TrialSettings
from quadcap.controller import lqr_gain, weights_or_default
from quadcap.formats import epsilon as epsilon_format
from quadcap.schema import SEED_LIMIT, ConfigError, check_number, draw_seed, memory_limit
from quadcap.specs import actuation, hover_controller

DEFAULT_TRIALS = TrialSettings.trials
DEFAULT_CONFIDENCE = 0.95
MAX_TRIALS = 10_000_000  # 1.4 GB of per-trial arrays, about 10 min on 2 cores
# Peak bytes a trial keeps: its 17 doubles and 2 flags in the core's batch, their NumPy copy and
# the joined chunks.
TRIAL_BYTES = 3 * (17 * 8 + 2)
MAX_WORKERS = 256  # local threads
# A local run of at least ESTIMATE_FROM trials is timed first on PROBE_TRIALS of them (the
# same trials again later: a trial's numbers depend on (seed, i) only) and refused, with the
# estimate, when it would take longer than recovery.TIME_LIMIT, unless allow_large.
ESTIMATE_FROM = 50_000
PROBE_TRIALS = 512


# ---------------------------------------------------------------- statistics


def wilson_interval(
    successes: int, trials: int, confidence: float = DEFAULT_CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (no continuity correction)."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ConfigError(
            f"wilson_interval: need 0 <= successes <= trials, trials >= 1, got "
            f"{successes} of {trials}"
        )
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence: expected a number in (0, 1), got {confidence}")
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)
    n, p = trials, successes / trials
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


# ---------------------------------------------------------------- the trial problem


@dataclass(frozen=True)
class TrialProblem:
    """Everything a trial needs, as plain data (picklable for Dask workers)."""

    airframe: Airframe  # the healthy airframe
    controller: str  # "pd" or "lqr"
    pd_gains: np.ndarray  # 4 x 2, [kp, kd] per channel [T, L, M, N]
    lqr_gain: np.ndarray  # 4 x 8 (zeros for the PD)
    h_ref: float
    psi_ref: float
    dt: float
    horizon: float
    rho: float
    tolerance: float  # absolute, raw state units (= fraction * rho)
    attitude_limit: float  # rad

    def spec(self) -> Any:
        spec = _core.EpsilonSpec()
        spec.actuation = actuation(self.airframe)
        spec.controller = hover_controller(
            self.controller, self.pd_gains, self.lqr_gain, self.h_ref, self.psi_ref
        )
        spec.dt, spec.horizon = self.dt, self.horizon
        spec.radius, spec.tolerance = self.rho, self.tolerance
        spec.attitude_limit = self.attitude_limit
        return spec


@dataclass(frozen=True)
class Chunk:
    """The arrays of trials first .. first + count - 1."""

    first: int
    initial_error: np.ndarray  # count x 8
    final_error: np.ndarray  # count x 8
    final_error_norm: np.ndarray  # count
    success: np.ndarray  # count, bool
    crashed: np.ndarray  # count, bool


def run_chunk(
    problem: TrialProblem,
    seed: int,
    first: int,
    count: int,
    threads: int = 1,
    progress: Callable[[int], None] | None = None,
) -> Chunk:
    """Runs one chunk of trials in C++ (GIL released, interruptible); threads <= 0 uses every
    core; progress(n) is called as trials finish."""
    b = interrupt.call(
        _core.run_trials, problem.spec(), seed, first, count, threads, progress=progress
    )
    return Chunk(
        first=int(b.first),
        initial_error=np.asarray(b.initial_error),
        final_error=np.asarray(b.final_error),
        final_error_norm=np.asarray(b.final_error_norm),
        success=np.asarray(b.success, dtype=bool),
        crashed=np.asarray(b.crashed, dtype=bool),
    )


def chunk_bounds(trials: int, chunk: int) -> list[tuple[int, int]]:
    """(first, count) of consecutive chunks of at most `chunk` trials."""
    return [(first, min(chunk, trials - first)) for first in range(0, trials, chunk)]


def healthy_rho(airframe: Airframe, settings: TrialSettings) -> tuple[float, str]:
    """rho and where it came from: the config's number, else rho_T of the healthy airframe."""
    if settings.rho is not None:
        return settings.rho, "config (assessment.epsilon_trials.rho)"
    recovery.check_enumeration(  # named for the config key (no override there)
        recovery.recovery_system(airframe),
        settings.horizon,
        settings.steps,
        False,
        "assessment.epsilon_trials.steps",
    )
    rho = recovery.airframe_recovery_degree(airframe, settings.horizon, settings.steps)
    return rho, f"rho_T of the healthy airframe (T = {settings.horizon:g} s, N = {settings.steps})"


def trial_problem(
    config: Config,
    *,
    controller: str | None = None,
    rho: float | None = None,
    tolerance: float | None = None,
) -> tuple[TrialProblem, str, TrialSettings]:
    """(problem, rho source, settings) for a validated `Config`; `controller`, `rho` and
    `tolerance` (fraction of rho) override the config."""
    ctl, sim = config.controller, config.sim
    controller = ctl.type if controller is None else controller
    if controller not in CONTROLLERS:
        raise ConfigError(
            f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}"
        )
    settings = config.assessment.trials
    if rho is not None:
        check_number(rho, "rho", positive=True, maximum=MAX_RHO)
        rho_value, rho_source = float(rho), "rho argument"
    else:
        rho_value, rho_source = healthy_rho(config.airframe, settings)
    if not rho_value > 0.0:
        raise ConfigError(
            f"rho: {rho_source} is {rho_value:g}; the healthy airframe has no recovery region "
            "to sample"
        )
    fraction = settings.tolerance if tolerance is None else tolerance
    fraction = check_number(fraction, "tolerance", positive=True, below=1.0)
    af = config.airframe
    gain = np.zeros((4, 8))
    if controller == "lqr":
        w = weights_or_default(af, ctl.lqr)
        gain = lqr_gain(af, w.q, w.r)
    problem = TrialProblem(
        airframe=af,
        controller=controller,
        pd_gains=ctl.gains,
        lqr_gain=gain,
        h_ref=ctl.h_ref,
        psi_ref=ctl.psi_ref,
        dt=sim.dt,
        horizon=settings.horizon,
        rho=rho_value,
        tolerance=fraction * rho_value,
        attitude_limit=sim.attitude_limit,
    )
    problem.spec().validate()
    return problem, rho_source, settings


# ---------------------------------------------------------------- execution


def _run_local(
    problem: TrialProblem,
    seed: int,
    bounds: list[tuple[int, int]],
    workers: int,
    progress: Callable[[int], None] | None,
) -> list[Chunk]:
    return [run_chunk(problem, seed, first, count, workers, progress) for first, count in bounds]


def _run_dask(
    problem: TrialProblem, seed: int, bounds: list[tuple[int, int]], client: Any
) -> list[Chunk]:
    futures = [
        client.submit(run_chunk, problem, seed, first, count, 1, pure=False)
        for first, count in bounds
    ]
    try:
        return list(client.gather(futures))
    except Exception as exc:  # e.g. workers without quadcap: say so in one line
        raise ConfigError(
            f"scheduler: a chunk failed on the cluster ({type(exc).__name__}: {exc}); "
            "the workers need the same quadcap installed"
        ) from None


def check_trial_time(
    problem: TrialProblem, seed: int, trials: int, workers: int, name: str
) -> float:
    """Estimated seconds of `trials` trials on `workers` threads, timed on the first
    PROBE_TRIALS; a ConfigError naming `name` beyond recovery.TIME_LIMIT."""
    start = time.perf_counter()
    run_chunk(problem, seed, 0, PROBE_TRIALS, workers)
    per_trial = (time.perf_counter() - start) / PROBE_TRIALS
    seconds = per_trial * trials
    if seconds > recovery.TIME_LIMIT:
        limit = recovery.duration_text(recovery.TIME_LIMIT)
        within = int(recovery.TIME_LIMIT / per_trial) // 1000 * 1000
        how = (
            "or pass `allow_large` to run it anyway"
            if "." not in name
            else "or measure epsilon once with `quadcap epsilon` and give assessment.epsilon_file"
        )
        raise ConfigError(
            f"{name}: {trials:,} trials take about {recovery.duration_text(seconds)} on "
            f"{workers} thread{'s' if workers != 1 else ''} ({per_trial * 1e3:.2g} ms each, "
            f"timed on {PROBE_TRIALS}; limit {limit}); use fewer trials (about {within:,} fit "
            f"in {limit}), {how}"
        )
    return seconds


def local_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass
class EpsilonRun:
    """One Monte Carlo: the settings, the per-trial arrays and epsilon with its interval."""

    problem: TrialProblem
    seed: int
    trials: int
    confidence: float
    rho_source: str
    rho_steps: int
    tolerance_fraction: float
    chunks: list[Chunk]
    workers: int | None  # local threads (None: a Dask cluster ran it)
    scheduler: str | None
    seconds: float
    summary: dict[str, Any] = field(default_factory=dict)

    def array(self, name: str) -> np.ndarray:
        return np.concatenate([getattr(c, name) for c in self.chunks])


def check_options(
    trials: Any,
    *,
    workers: Any = None,
    scheduler: str | None = None,
    chunk: Any = None,
    rho: Any = None,
    tolerance: Any = None,
) -> tuple[int, int | None, int | None]:
    """(trials, workers, chunk) checked, and the overrides' ranges: the command checks its input
    with this before its output file and any work."""
    trials = int(check_number(trials, "trials", integer=True, minimum=1, maximum=MAX_TRIALS))
    if trials * TRIAL_BYTES > memory_limit() / 2:
        raise ConfigError(
            f"trials: {trials:,} trials keep about {trials * TRIAL_BYTES / 1e9:.2g} GB of "
            f"per-trial results, more than half the memory ({memory_limit() / 2e9:.2g} GB)"
        )
    if workers is not None:
        workers = int(
            check_number(workers, "workers", integer=True, minimum=1, maximum=MAX_WORKERS)
        )
    check_local(workers, scheduler)
    if chunk is not None:
        chunk = int(check_number(chunk, "chunk", integer=True, minimum=1))
    if rho is not None:
        check_number(rho, "rho", positive=True, maximum=MAX_RHO)
    if tolerance is not None:
        check_number(tolerance, "tolerance", positive=True, below=1.0)
    return trials, workers, chunk


def measure_epsilon(
    config: Config,
    trials: int = DEFAULT_TRIALS,
    seed: int | None = None,
    *,
    controller: str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
    rho: float | None = None,
    tolerance: float | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    connect_timeout: float = CONNECT_TIMEOUT,
    allow_large: bool = False,
    name: str = "trials",
    progress: Callable[[int], None] | None = None,
) -> EpsilonRun:
    """epsilon of the config's (or the given) controller. Local runs use `workers` threads
    (default every core) and one C++ batch unless `chunk` is given; `scheduler` sends chunks
    (default: four per cluster thread) to a Dask cluster instead. Same seed, same numbers.
    A local run estimated longer than recovery.TIME_LIMIT is refused (check_trial_time; `name`
    is the trial count's name in the message) unless allow_large."""
    trials, workers, chunk = check_options(
        trials, workers=workers, scheduler=scheduler, chunk=chunk, rho=rho, tolerance=tolerance
    )
    if seed is None:
        seed = draw_seed()
    seed = int(check_number(seed, "seed", integer=True, minimum=0, below=SEED_LIMIT))
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence: expected a number in (0, 1), got {confidence}")
    problem, rho_source, settings = trial_problem(
        config, controller=controller, rho=rho, tolerance=tolerance
    )
    client = connect(scheduler, connect_timeout) if scheduler is not None else None
    start = time.perf_counter()
    try:
        if client is not None:
            size = chunk or max(1, math.ceil(trials / (4 * cluster_threads(client))))
            chunks = _run_dask(problem, seed, chunk_bounds(trials, size), client)
            if progress is not None:
                progress(trials)
            used_workers = None
        else:
            used_workers = workers or local_cores()
            if trials >= ESTIMATE_FROM and not allow_large:
                check_trial_time(problem, seed, trials, used_workers, name)
            size = chunk or trials
            chunks = _run_local(problem, seed, chunk_bounds(trials, size), used_workers, progress)
    finally:
        if client is not None:
            client.close()
    run = EpsilonRun(
        problem=problem,
        seed=seed,
        trials=trials,
        confidence=confidence,
        rho_source=rho_source,
        rho_steps=settings.steps,
        tolerance_fraction=problem.tolerance / problem.rho,
        chunks=chunks,
        workers=used_workers,
        scheduler=scheduler,
        seconds=time.perf_counter() - start,
    )
    run.summary = summarise(run)
    return run


def summarise(run: EpsilonRun) -> dict[str, Any]:
    success = run.array("success")
    successes = int(success.sum())
    low, high = wilson_interval(successes, run.trials, run.confidence)
    p = run.problem
    return {
        "epsilon": successes / run.trials,
        "ci_low": low,
        "ci_high": high,
        "confidence": run.confidence,
        "trials": run.trials,
        "successes": successes,
        "crashed": int(run.array("crashed").sum()),
        "seed": run.seed,
        "airframe": p.airframe.name,
        "controller": p.controller,
        "rho": p.rho,
        "rho_source": run.rho_source,
        "tolerance": run.tolerance_fraction,
        "tolerance_abs": p.tolerance,
        "horizon": p.horizon,
        "dt": p.dt,
        "workers": run.workers,
        "scheduler": run.scheduler,
        "chunks": len(run.chunks),
        "seconds": run.seconds,
    }


def format_summary(summary: dict[str, Any]) -> str:
    s = summary
    where = (
        f"Dask scheduler {s['scheduler']}, {s['chunks']} chunks"
        if s["scheduler"]
        else f"{s['workers']} local thread{'s' if s['workers'] != 1 else ''}"
    )
    return "\n".join(
        [
            f"{s['airframe']}, {s['controller'].upper()} controller: epsilon = {s['epsilon']:.4f}"
            f"  ({s['confidence']:.0%} Wilson interval {s['ci_low']:.4f} .. {s['ci_high']:.4f})",
            f"  {s['successes']} of {s['trials']} trials within {s['tolerance']:g} rho = "
            f"{s['tolerance_abs']:.4g} of the origin after {s['horizon']:g} s "
            f"({s['crashed']} crashed)",
            f"  initial errors: norm uniform in [0, rho], rho = {s['rho']:.4f} "
            f"({s['rho_source']}; raw state units), uniform direction",
            f"  seed {s['seed']}, {where}, {s['seconds']:.2f} s",
        ]
    )


def write_epsilon(run: EpsilonRun, path: str | Path, config_text: str) -> None:
    """The run's results file (quadcap.formats.epsilon), written atomically."""
    p = run.problem
    epsilon_format.write(
        path,
        arrays={name: run.array(name) for name in epsilon_format.ARRAYS},
        summary=run.summary,
        settings={
            "airframe": p.airframe.name,
            "controller": p.controller,
            "horizon_s": p.horizon,
            "dt_s": p.dt,
            "rho": p.rho,
            "rho_source": run.rho_source,
            "rho_steps": run.rho_steps,
            "tolerance": run.tolerance_fraction,
            "tolerance_abs": p.tolerance,
            "attitude_limit_rad": p.attitude_limit,
            "h_ref_m": p.h_ref,
            "psi_ref_rad": p.psi_ref,
            "sampling": "norm uniform in [0, rho], direction uniform on the unit 8-sphere; "
            "trial i's stream keyed by (seed, i)",
        },
        pd_gains=p.pd_gains,
        lqr_gain=p.lqr_gain if p.controller == "lqr" else None,
        config_text=config_text,
        seed=run.seed,
    )
