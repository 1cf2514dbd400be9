"""Replay of recorded PX4 flights: the simulation's assessment (fault EKF, k_hat, rho_hat, P) in
C++ on a log's measured states and thrust commands, then fault events and the summary.

Data flow: `Config` -> `scenario.plan` (rho_hat's surrogate and epsilon resolved) -> per log:
`flightlog.read_flight_log` (one clock) -> `_core.run_replay` (GIL released) -> arrays ->
events / summary -> `formats.replay`. Many logs run in processes on every core, or as tasks on
a Dask cluster; each task reads, assesses and writes one log and returns its table row.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadcap import _core, cluster, flightlog, interrupt
from quadcap.config import Config, EventRule, measure_units
from quadcap.flightlog import FlightLog
from quadcap.formats import replay as replay_format
from quadcap.formats.hdf5 import check_output, staged, together
from quadcap.scenario import (
    Plan,
    assessment_attrs,
    core_fit,
    ekf_tuning,
    exact_margin_table,
    plan,
    rigid_body,
)
from quadcap.schema import ConfigError, check_number

# ---------------------------------------------------------------- events


def _lasting_runs(time: np.ndarray, mask: np.ndarray, duration: float) -> np.ndarray:
    """First indices of the runs of True in mask that last at least `duration` (from their
    first to their last sample)."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return starts[time[stops - 1] - time[starts] >= duration]


def fault_events(
    time: np.ndarray, k_hat: np.ndarray, rule: EventRule | None = None
) -> list[dict[str, Any]]:
    """Fault events of each rotor (1-based), in onset order: onset and end in s of the log
    clock (end None: still active at the end of the log), health the mean k_hat during it.

    An event starts when k_hat_i has stayed below `onset_below` for `min_duration` (onset: when
    it fell below) and ends when it has stayed above `end_above` for `min_duration` (end: when
    it rose above). The band between the thresholds neither starts nor ends an event
    (hysteresis), and the durations debounce both edges: a dip of the noise starts nothing, and
    an underdetermined k_hat (six rotors, four equations) that wanders back for a moment does
    not split an event. Healthy synthetic flights (tests/test_replay.py; noise as PX4's
    estimator logs it, rates of 250 Hz or PX4's default 10-50 Hz) keep k_hat above 0.90 (RMS
    deviation 0.02) and never below 0.92 for more than 0.06 s, so the defaults (0.85 for 1 s)
    are far outside them; real flights are noisier, and the debounce keeps their dips quiet.
    `rule` None: the defaults."""
    rule = rule or EventRule()
    time = np.asarray(time, dtype=float)
    k_hat = np.asarray(k_hat, dtype=float)
    events: list[dict[str, Any]] = []
    for rotor in range(k_hat.shape[1]):
        k = k_hat[:, rotor]
        onsets = _lasting_runs(time, k < rule.onset_below, rule.min_duration)
        ends = _lasting_runs(time, k > rule.end_above, rule.min_duration)
        while onsets.size:
            a = int(onsets[0])
            later = ends[ends > a]
            b = int(later[0]) if later.size else None
            events.append(
                {
                    "rotor": rotor + 1,
                    "onset": float(time[a]),
                    "end": None if b is None else float(time[b]),
                    "health": float(np.mean(k[a:b])),
                }
            )
            if b is None:
                break
            onsets = onsets[onsets > b]
    return sorted(events, key=lambda e: (e["onset"], e["rotor"]))


def intervals(time: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[start, end] of each run of True in mask (end: the first False after it, or the last
    time)."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate([[False], mask, [False]]).astype(np.int8))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [
        [float(time[a]), float(time[b] if b < len(time) else time[-1])]
        for a, b in zip(starts, stops, strict=True)
    ]


# ---------------------------------------------------------------- C++ objects


def per_step_tuning(config: Config, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R_d) as per-step variances at the log's step dt: spectral densities times dt;
    per-step values of the scenario's sim.dt rescaled to the same density."""
    est = config.estimator
    scale = dt if est.tuning == "spectral" else dt / config.sim.dt
    return est.q * scale, est.r_d * scale


def build_spec(p: Plan, dt: float) -> Any:
    c = p.config
    af, est = c.airframe, c.estimator
    spec = _core.ReplaySpec()
    spec.body = rigid_body(af)
    spec.B_f, spec.f_min, spec.f_max = af.B_f, af.f_min, af.f_max
    spec.dt = dt
    spec.ekf = ekf_tuning(est, *per_step_tuning(c, dt))
    spec.guard_fraction, spec.tie_break = est.guard, est.tie_break
    spec.fit = core_fit(p.fit)
    spec.epsilon = p.epsilon
    spec.capability_from_exact = c.assessment.capability_from == "exact"
    spec.margin = exact_margin_table(c)
    return spec


# ---------------------------------------------------------------- one log


@dataclass
class ReplayRun:
    """One replayed log: the aligned log, the assessment arrays (one row per clock tick, by
    formats.replay key) and the summary."""

    plan: Plan
    flight: FlightLog
    arrays: dict[str, np.ndarray]
    summary: dict[str, Any]

    @property
    def time(self) -> np.ndarray:
        return self.flight.time[: len(self.arrays[replay_format.P])]


def check_window(start: float | None, end: float | None) -> None:
    for name, value in (("--start", start), ("--end", end)):
        if value is not None:
            check_number(value, name, minimum=0.0)
    if start is not None and end is not None and start >= end:
        raise ConfigError(f"--start: {start:g} s is not before --end ({end:g} s)")


def assess(p: Plan, flight: FlightLog) -> ReplayRun:
    """The assessment of an aligned log and its summary."""
    result = interrupt.call(_core.run_replay, build_spec(p, flight.dt), flight.x, flight.f)
    rows = len(np.asarray(result.capability))
    arrays = {
        replay_format.MEASURED_X: flight.x[:rows],
        replay_format.ESTIMATE_X: np.asarray(result.x_hat),
        replay_format.ESTIMATE_D: np.asarray(result.d_hat),
        replay_format.ESTIMATE_K: np.asarray(result.k_hat),
        replay_format.COMMAND_F: flight.f[:rows],
        replay_format.P: np.asarray(result.capability),
        replay_format.RHO_FIT: np.asarray(result.rho_fit),
        replay_format.RHO_EXACT: np.asarray(result.rho_exact),
    }
    run = ReplayRun(p, flight, arrays, {})
    failure = None if np.isnan(result.failure_time) else float(flight.time[0] + result.failure_time)
    run.summary = summarise(run, failure)
    return run


def replay(
    path: str | Path,
    config: Config | Plan,
    start: float | None = None,
    end: float | None = None,
) -> ReplayRun:
    """Reads, aligns and assesses one log (a `.ulg` file or a ulog2csv folder); start/end
    (s of the log clock) replace the flight window of vehicle_land_detected."""
    check_window(start, end)
    p = config if isinstance(config, Plan) else plan(config)
    settings = replace(p.config.log, start=start, end=end)
    flight = flightlog.read_flight_log(path, settings, p.config.airframe.f_max)
    return assess(p, flight)


def summarise(run: ReplayRun, failure: float | None = None) -> dict[str, Any]:
    a, flight, time = run.arrays, run.flight, run.time
    p = a[replay_format.P]
    rho = a[replay_format.RHO_EXACT]
    i_min = int(np.argmin(p))
    return {
        "log": flight.identity,
        "airframe": run.plan.config.airframe.name,
        "window": [float(time[0]), float(time[-1])],
        "window_source": flight.window_source,
        "dt": flight.dt,
        "rate_topic": flight.rate_topic,
        "command_topic": flight.command_topic,
        "thrust": flight.thrust_info,
        "epsilon": run.plan.epsilon,
        "epsilon_source": run.plan.epsilon_source,
        "events": fault_events(time, a[replay_format.ESTIMATE_K], run.plan.config.log.events),
        "capability_min": float(p[i_min]),
        "capability_min_time": float(time[i_min]),
        "rho_hat_exact_min": float(np.nanmin(rho)) if np.isfinite(rho).any() else None,
        "hover_infeasible": intervals(time, rho <= 0.0),
        "estimate_failure_time": failure,
    }


def format_summary(summary: dict[str, Any]) -> str:
    log = summary["log"]
    w = summary["window"]
    lines = [
        f"{log['file']}: {summary['airframe']}, {w[1] - w[0]:.1f} s assessed "
        f"([{w[0]:.2f}, {w[1]:.2f}] s of the log clock, {summary['window_source']}), "
        f"{1 / summary['dt']:.0f} Hz",
    ]
    if not summary["events"]:
        lines.append("  no fault events")
    for e in summary["events"]:
        end = "still active" if e["end"] is None else f"to {e['end']:.2f} s"
        lines.append(
            f"  rotor {e['rotor']}: from {e['onset']:.2f} s {end}, mean health {e['health']:.3f}"
        )
    infeasible = summary["hover_infeasible"]
    total = sum(b - a for a, b in infeasible)
    rho = summary["rho_hat_exact_min"]
    lines.append(
        f"  capability P min        {summary['capability_min']:.3f} at "
        f"{summary['capability_min_time']:.2f} s"
    )
    lines.append(f"  rho_hat (exact) min     {'n/a' if rho is None else f'{rho:.4f}'}")
    lines.append(
        f"  hover infeasible        {total:.2f} s in {len(infeasible)} intervals"
        + (f" (first at {infeasible[0][0]:.2f} s)" if infeasible else "")
    )
    return "\n".join(lines)


def write_results(run: ReplayRun, path: str | Path) -> None:
    """The replay's results file (quadcap.formats.replay), written atomically."""
    replay_format.write(
        path,
        time=run.time,
        arrays=run.arrays,
        command=run.flight.command[: len(run.time)],
        command_topic=run.flight.command_topic,
        identity=run.flight.identity,
        summary=run.summary,
        assessment=assessment_attrs(run.plan),
        rho_units=measure_units(run.plan.config.assessment.measure),
        config_text=run.plan.config.text,
    )


# ---------------------------------------------------------------- many logs


def log_name(path: str | Path) -> str:
    """The name a log's results take: the file stem, or a CSV folder's name."""
    path = Path(path)
    return path.stem if path.suffix.lower() == ".ulg" else path.name


def expand_logs(paths: list[str]) -> list[Path]:
    """LOG arguments as logs: a `.ulg` file, a folder of `.ulg` files (each one log), or a
    folder of one log's ulog2csv files."""
    logs: list[Path] = []
    for name in paths:
        path = Path(name)
        ulgs = sorted(path.glob("*.ulg")) if path.is_dir() else []
        logs.extend(ulgs if ulgs else [path])
    return logs


def replay_one(
    path: str | Path,
    p: Plan,
    start: float | None,
    end: float | None,
    output: str | Path,
) -> dict[str, Any]:
    """Replays one log and writes its results file; the row of the summary table, with the
    error (one line) instead when the log cannot be assessed. Runs in a worker process or on a
    Dask worker (which must see the log's path)."""
    try:
        run = replay(path, p, start, end)
        write_results(run, output)
    except (ValueError, OSError) as exc:  # ConfigError, a core argument check, an I/O error
        return {"log": str(path), "status": "error", "error": str(exc), "output": None}
    return {"log": str(path), "status": "ok", "output": str(output), "summary": run.summary}


def replay_many(
    logs: list[Path],
    p: Plan,
    outputs: list[Path],
    start: float | None = None,
    end: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Rows of `replay_one` for every log (in order): on `workers` processes (default: every
    core), or as one task per log on the Dask cluster at `scheduler`. progress(1) is called as
    each log's row comes in."""
    check_window(start, end)
    jobs = list(zip(logs, outputs, strict=True))

    def collect(waits: list[Callable[[], dict[str, Any]]]) -> list[dict[str, Any]]:
        rows = []
        for wait in waits:  # in order, each as it completes
            rows.append(wait())
            if progress is not None:
                progress(1)
        return rows

    if scheduler is not None:
        client = cluster.connect(scheduler)
        try:
            return collect(
                [
                    client.submit(replay_one, str(log), p, start, end, str(out), pure=False).result
                    for log, out in jobs
                ]
            )
        finally:
            client.close()
    count = min(len(logs), workers or os.cpu_count() or 1)
    if count <= 1:
        return collect(
            [functools.partial(replay_one, log, p, start, end, out) for log, out in jobs]
        )
    # Interrupted, the command stops its workers at once (a log's C++ loop cannot be left
    # otherwise); what they had written is removed (formats.hdf5.together). A signal during
    # the forks is held: raised in the fork hooks it would be swallowed ("Exception ignored").
    pool = None
    try:
        with interrupt.deferred():
            pool = multiprocessing.Pool(count, initializer=interrupt.worker)
        rows = collect(
            [pool.apply_async(replay_one, (log, p, start, end, out)).get for log, out in jobs]
        )
    except BaseException:
        if pool is not None:
            pool.terminate()
        raise
    else:
        pool.close()
    finally:
        if pool is not None:
            pool.join()
    return rows


EVENTS_TABLE = "events.csv"  # the table of several logs' events, beside their results files


def output_paths(logs: list[Path], output: str | None, force: bool) -> tuple[list[Path], Path]:
    """(results file per log, events table), checked before any work: one log writes
    `output` (default <log name>.h5 in the working directory) and <stem>-events.csv beside it;
    several write <log name>.h5 each and events.csv into the folder `output` (default: the
    working directory)."""
    names = [log_name(p) for p in logs]
    if len(set(names)) < len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"LOG: two logs named {twice!r} would write the same results file")
    if len(logs) == 1 and not (output and Path(output).is_dir()):
        result = check_output(Path(output or f"{names[0]}.h5"), "-o/--output", force)
        table = check_output(result.with_name(f"{result.stem}-events.csv"), "events table", force)
        return [result], table
    folder = Path(output) if output else Path.cwd()
    if not folder.is_dir():
        raise ConfigError(f"-o/--output: {folder} is not a folder (several logs)")
    results = [check_output(folder / f"{n}.h5", "-o/--output", force) for n in names]
    return results, check_output(folder / EVENTS_TABLE, "events table", force)


def replay_logs(
    logs: list[Path],
    config: Config,
    outputs: list[Path],
    table: Path,
    start: float | None = None,
    end: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """`quadcap replay`: every log's results file and the events table of all of them; the
    rows of that table. A single local log's error is raised (nothing is written); with several,
    a bad log is a row with its error and does not stop the others. progress(1) per log."""
    if workers is not None and scheduler is not None:
        raise ConfigError("--workers: local processes; with --scheduler the cluster's workers run")
    check_window(start, end)
    p = plan(config)
    if len(logs) > 1 or scheduler is not None:
        with together():  # every results file and the events table appear together
            files = [staged(out) for out in outputs]
            rows = replay_many(logs, p, files, start, end, workers, scheduler, progress)
            for row, out in zip(rows, outputs, strict=True):
                if row["output"] is not None:
                    row["output"] = str(out)
            replay_format.write_events(table, rows)
        return rows
    with together():  # the results file and its events table appear together
        run = replay(logs[0], p, start, end)
        write_results(run, outputs[0])
        rows = [
            {"log": str(logs[0]), "status": "ok", "output": str(outputs[0]), "summary": run.summary}
        ]
        replay_format.write_events(table, rows)
    if progress is not None:
        progress(1)
    return rows
