"""The controller coefficient epsilon (SPEC 6.2; paper section 3.4, eq. 28): `quadcap epsilon`.

For the healthy airframe and one hover controller, S initial errors e0 = x0 - x_ref are drawn
with norm uniform in [0, rho] and a direction uniform on the unit sphere of the 8-D state; the
norm is taken in raw state units (rad, m, rad/s, m/s), as the paper does. Each trial runs the
noise-free nonlinear closed loop (the scenario's dt, RK4, clipped allocation, the controller
seeing the true state) for the horizon T (default 0.8 s) and succeeds when
||e(T)|| <= tolerance * rho (default tolerance 0.1) without crossing the attitude limit.
epsilon = successes / S, with a Wilson score interval.

rho is the recovery-region degree rho_T of the healthy airframe (SPEC 4.3) with the same T and
N = 8 steps unless the config or `--rho` gives a number: the paper's ball of states that some
admissible input brings back to the origin in T.

Trial i's random numbers depend on (seed, i) only (C++ `TrialRandom`), so the trials can be cut
into any chunks and run on any number of threads, locally or on a Dask cluster
(`scheduler=ADDRESS`, optional extra `quadcap[dask]`), with bit-identical results.

Data flow: config -> `TrialProblem` (plain arrays, picklable for Dask) -> `_core.EpsilonSpec` ->
C++ batches (GIL released) -> arrays -> summary / HDF5.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcap import _core
from quadcap.airframe import STATES, Airframe
from quadcap.cluster import CONNECT_TIMEOUT, cluster_threads, connect
from quadcap.config import ConfigError, Section, check_number
from quadcap.controller import CONTROLLERS, lqr_gain, weights_or_default

DEFAULT_TRIALS = 10_000
DEFAULT_HORIZON = 0.8  # s, the paper's check time
DEFAULT_RHO_STEPS = 8  # N of rho_T (quadcap.recovery's default)
DEFAULT_TOLERANCE = 0.1  # success radius as a fraction of rho
DEFAULT_CONFIDENCE = 0.95
SEED_LIMIT = 2**63
STATE_UNITS = "rad, rad, rad, m, rad/s, rad/s, rad/s, m/s"
NORM_NOTE = "Euclidean norm of the raw 8-D state error (rad, m, rad/s, m/s mixed, as the paper)"


# ---------------------------------------------------------------- config


@dataclass(frozen=True)
class TrialSettings:
    """`assessment.epsilon_trials` (all optional)."""

    horizon: float = DEFAULT_HORIZON  # s
    rho: float | None = None  # None: rho_T of the healthy airframe (T = horizon, N = steps)
    steps: int = DEFAULT_RHO_STEPS
    tolerance: float = DEFAULT_TOLERANCE  # fraction of rho


def parse_trial_settings(asm: Section) -> TrialSettings:
    if not asm.has("epsilon_trials"):
        asm.raw("epsilon_trials", None)
        return TrialSettings()
    s = asm.section("epsilon_trials")
    horizon = s.number("horizon", DEFAULT_HORIZON, positive=True)
    rho_value = s.raw("rho", "recovery")
    rho = (
        None
        if rho_value == "recovery"
        else check_number(rho_value, s.key_path("rho"), positive=True)
    )
    steps = int(s.number("steps", DEFAULT_RHO_STEPS, integer=True, minimum=1))
    tolerance = s.number("tolerance", DEFAULT_TOLERANCE, positive=True)
    s.done()
    return TrialSettings(horizon=horizon, rho=rho, steps=steps, tolerance=tolerance)


def read_epsilon_file(path: str | Path) -> dict[str, Any]:
    """The result attributes of a `quadcap epsilon` HDF5 file (OSError / KeyError if it is not)."""
    import h5py

    with h5py.File(path, "r") as f:
        if f.attrs.get("kind") != "epsilon":
            raise KeyError("not a quadcap epsilon file")
        out = {k: f.attrs[k] for k in ("epsilon", "ci_low", "ci_high", "trials", "seed")}
        out.update(dict(f["settings"].attrs))
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in out.items()}


def parse_epsilon(asm: Section, base: Path, airframe: Airframe, controller: str) -> tuple:
    """(epsilon, source) from `assessment.epsilon: value` or `assessment.epsilon_file: FILE`
    (a `quadcap epsilon` results file for this airframe and controller)."""
    if asm.has("epsilon") and asm.has("epsilon_file"):
        raise ConfigError(f"{asm.path}: give epsilon or epsilon_file, not both")
    if not asm.has("epsilon_file"):
        if not asm.has("epsilon"):
            raise ConfigError(
                f"{asm.key_path('epsilon')}: missing (required: a value in (0, 1], or "
                "epsilon_file: a `quadcap epsilon` results file)"
            )
        asm.raw("epsilon_file", None)
        return asm.number("epsilon", positive=True, maximum=1.0), "config"
    asm.raw("epsilon", None)
    key = asm.key_path("epsilon_file")
    name = asm.raw("epsilon_file")
    if not isinstance(name, str):
        raise ConfigError(f"{key}: expected a file name, got {name!r}")
    path = Path(name) if Path(name).is_absolute() else base / name
    try:
        info = read_epsilon_file(path)
    except (OSError, KeyError) as exc:
        reason = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise ConfigError(f"{key}: cannot read an epsilon from {path} ({reason})") from None
    if info.get("controller") != controller:
        raise ConfigError(
            f"{key}: {path} measured the {info.get('controller')} controller, "
            f"the scenario uses {controller}"
        )
    if info.get("airframe") != airframe.name:
        raise ConfigError(
            f"{key}: {path} measured airframe {info.get('airframe')!r}, "
            f"the scenario flies {airframe.name!r}"
        )
    epsilon = float(info["epsilon"])
    if not 0.0 < epsilon <= 1.0:
        raise ConfigError(f"{key}: {path} has epsilon = {epsilon}, which cannot scale P")
    return epsilon, str(path)


# ---------------------------------------------------------------- statistics


def wilson_interval(
    successes: int, trials: int, confidence: float = DEFAULT_CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (no continuity correction)."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(
            f"wilson_interval: need 0 <= successes <= trials, trials >= 1, got "
            f"{successes} of {trials}"
        )
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: expected a number in (0, 1), got {confidence}")
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)
    n, p = trials, successes / trials
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


# ---------------------------------------------------------------- the trial problem


@dataclass(frozen=True)
class TrialProblem:
    """Everything a trial needs, as plain numbers and arrays (picklable for Dask workers)."""

    airframe: str
    mass: float
    gravity: float
    inertia: tuple[float, float, float]
    B_f: np.ndarray  # noqa: N815 - the field's name
    f_min: np.ndarray
    f_max: np.ndarray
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
        body = _core.RigidBody()
        body.mass, body.gravity, body.inertia = self.mass, self.gravity, self.inertia
        spec.body = body
        spec.B_f, spec.f_min, spec.f_max = self.B_f, self.f_min, self.f_max
        spec.controller = getattr(_core.ControllerType, self.controller)
        gains = _core.PdGains()
        gains.kp, gains.kd = self.pd_gains[:, 0], self.pd_gains[:, 1]
        spec.gains = gains
        spec.lqr_gain = self.lqr_gain
        ref = _core.HoverReference()
        ref.h, ref.psi = self.h_ref, self.psi_ref
        spec.reference = ref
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


def run_chunk(problem: TrialProblem, seed: int, first: int, count: int, threads: int = 1) -> Chunk:
    """Runs one chunk of trials in C++ (GIL released); threads <= 0 uses every core."""
    b = _core.run_trials(problem.spec(), seed, first, count, threads)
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
    from quadcap import recovery

    rho = recovery.airframe_recovery_degree(airframe, settings.horizon, settings.steps)
    return rho, f"rho_T of the healthy airframe (T = {settings.horizon:g} s, N = {settings.steps})"


def trial_problem(
    config: Any,
    *,
    controller: str | None = None,
    rho: float | None = None,
    tolerance: float | None = None,
) -> tuple[TrialProblem, str, TrialSettings]:
    """(problem, rho source, settings) for a validated scenario `Config`; `controller`, `rho`
    and `tolerance` (fraction of rho) override the config."""
    s = config.scenario
    if s is None:
        raise ConfigError(
            "config: epsilon needs a scenario config (controller, sim, truth_noise, estimator, "
            "assessment), not only an airframe"
        )
    controller = s.controller if controller is None else controller
    if controller not in CONTROLLERS:
        raise ConfigError(
            f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}"
        )
    settings = s.epsilon_trials or TrialSettings()
    if rho is not None:
        check_number(rho, "--rho", positive=True)
        rho_value, rho_source = float(rho), "--rho"
    else:
        rho_value, rho_source = healthy_rho(config.airframe, settings)
    if not rho_value > 0.0:
        raise ConfigError(
            f"rho: {rho_source} is {rho_value:g}; the healthy airframe has no recovery region "
            "to sample"
        )
    fraction = settings.tolerance if tolerance is None else tolerance
    fraction = check_number(fraction, "tolerance", positive=True)
    af = config.airframe
    gain = np.zeros((4, 8))
    if controller == "lqr":
        w = weights_or_default(af, s.lqr)
        gain = lqr_gain(af, w.q, w.r)
    from quadcap.scenario import CHANNELS

    pd_gains = np.array([s.gains[c] for c in CHANNELS], dtype=float)
    if controller == "pd" and not np.any(pd_gains):
        raise ConfigError("controller.gains: the pd controller needs gains; the config has none")
    problem = TrialProblem(
        airframe=af.name,
        mass=af.mass,
        gravity=af.gravity,
        inertia=tuple(af.inertia),
        B_f=af.B_f,
        f_min=af.f_min,
        f_max=af.f_max,
        controller=controller,
        pd_gains=pd_gains,
        lqr_gain=gain,
        h_ref=s.h_ref,
        psi_ref=s.psi_ref,
        dt=s.dt,
        horizon=settings.horizon,
        rho=rho_value,
        tolerance=fraction * rho_value,
        attitude_limit=s.attitude_limit,
    )
    problem.spec().validate()
    return problem, rho_source, settings


# ---------------------------------------------------------------- execution


def _run_local(
    problem: TrialProblem, seed: int, bounds: list[tuple[int, int]], workers: int
) -> list[Chunk]:
    return [run_chunk(problem, seed, first, count, workers) for first, count in bounds]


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
            f"--scheduler: a chunk failed on the cluster ({type(exc).__name__}: {exc}); "
            "the workers need the same quadcap installed"
        ) from None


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


def measure_epsilon(
    config: Any,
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
) -> EpsilonRun:
    """epsilon of the config's (or the given) controller. Local runs use `workers` threads
    (default every core) and one C++ batch unless `chunk` is given; `scheduler` sends chunks
    (default: four per cluster thread) to a Dask cluster instead. Same seed, same numbers."""
    trials = int(check_number(trials, "trials", integer=True, minimum=1))
    if seed is None:
        seed = secrets.randbelow(SEED_LIMIT)
    seed = int(check_number(seed, "seed", integer=True, minimum=0, maximum=SEED_LIMIT - 1))
    if workers is not None:
        workers = int(check_number(workers, "workers", integer=True, minimum=1))
        if scheduler is not None:
            raise ConfigError("workers: local threads; with a scheduler the cluster's workers run")
    if chunk is not None:
        chunk = int(check_number(chunk, "chunk", integer=True, minimum=1))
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
            used_workers = None
        else:
            used_workers = workers or local_cores()
            chunks = _run_local(problem, seed, chunk_bounds(trials, chunk or trials), used_workers)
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
        "airframe": p.airframe,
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
    """The HDF5 file of a Monte Carlo, written atomically: per-trial datasets `initial_error`,
    `final_error`, `final_error_norm`, `success`, `crashed`; root attributes epsilon, ci_low,
    ci_high, trials, successes (and quadcap's config, version, seed, created); `settings` group
    attributes; the controller's gains in `controller/`."""
    from quadcap.io import results_file, write_series

    s, p = run.summary, run.problem
    with results_file(path, config_text=config_text, seed=run.seed) as f:
        f.attrs["kind"] = "epsilon"
        for key in ("epsilon", "ci_low", "ci_high", "confidence", "trials", "successes", "crashed"):
            f.attrs[key] = s[key]
        f.attrs["summary"] = json.dumps(s)
        ds = write_series(f, "initial_error", run.array("initial_error"), STATE_UNITS)
        ds.attrs["columns"] = ", ".join(STATES)
        ds.attrs["definition"] = "x0 - x_ref (yaw error wrapped to [-pi, pi))"
        ds = write_series(f, "final_error", run.array("final_error"), STATE_UNITS)
        ds.attrs["columns"] = ", ".join(STATES)
        ds.attrs["definition"] = "x(T) - x_ref, or at the crash step for crashed trials"
        ds = write_series(f, "final_error_norm", run.array("final_error_norm"), "raw state norm")
        ds.attrs["norm"] = NORM_NOTE
        write_series(f, "success", run.array("success").astype(np.uint8), "1 = success")
        write_series(f, "crashed", run.array("crashed").astype(np.uint8), "1 = attitude limit")
        settings = f.create_group("settings")
        settings.attrs.update(
            {
                "airframe": p.airframe,
                "controller": p.controller,
                "horizon_s": p.horizon,
                "dt_s": p.dt,
                "rho": p.rho,
                "rho_source": run.rho_source,
                "rho_steps": run.rho_steps,
                "tolerance": run.tolerance_fraction,
                "tolerance_abs": p.tolerance,
                "norm": NORM_NOTE,
                "attitude_limit_rad": p.attitude_limit,
                "h_ref_m": p.h_ref,
                "psi_ref_rad": p.psi_ref,
                "sampling": "norm uniform in [0, rho], direction uniform on the unit 8-sphere; "
                "trial i's stream keyed by (seed, i)",
            }
        )
        ctl = f.create_group("controller")
        write_series(ctl, "pd_gains", p.pd_gains, "kp, kd per channel T, L, M, N")
        if p.controller == "lqr":
            write_series(ctl, "lqr_gain", p.lqr_gain, "u [N, N m] per state unit")
