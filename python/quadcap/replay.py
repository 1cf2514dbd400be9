"""Replay of recorded PX4 and ArduPilot flights: the simulation's assessment (fault EKF, k_hat,
rho_hat, P) in C++ on a log's measured states and thrust commands, then fault events and the
summary.

Data flow: `Config` -> `scenario.plan` (facet table, rho_hat's surrogate and epsilon resolved
once) -> per log:
`flightlog.read_raw` -> `mixer.check_outputs` (outputs that left the mixer) -> `flightlog.align`
(one clock) -> `_core.run_replay` (GIL released) -> arrays ->
events / summary -> `formats.replay`. Many logs run in processes on every core, or as tasks on
a Dask cluster; each task reads, assesses and writes one log and returns its table row.
"""

from __future__ import annotations

import functools
import multiprocessing
import multiprocessing.connection
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, cast

import numpy as np

from quadcap import _core, cluster, diagnosis, flightlog, interrupt, mixer, vehicle
from quadcap.airframe import STATES
from quadcap.config import Config, measure_units
from quadcap.flightlog import FlightLog
from quadcap.formats import replay as replay_format
from quadcap.formats.hdf5 import check_name, check_output, staged, together
from quadcap.scenario import assessment_attrs, plan
from quadcap.schema import ConfigError, check_number, reads
from quadcap.specs import Plan, actuation, assessment_settings, capability_scale, per_step_tuning

# ---------------------------------------------------------------- summaries


def intervals(time: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[start, end] of each run of True in mask (end: the first False after it, or the last
    time)."""
    return [[float(time[a]), float(time[min(b, len(time) - 1)])] for a, b in diagnosis.runs(mask)]


# ---------------------------------------------------------------- C++ objects


def build_spec(p: Plan, dt: float) -> Any:
    """The replay's spec at the log clock's step dt."""
    spec = _core.ReplaySpec()
    spec.actuation = actuation(p.config.airframe)
    spec.dt = dt
    spec.assessment = assessment_settings(p, dt, capability_scale(p))  # §9.4's norm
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
    """The flight window's bounds (s of the log clock), each >= 0, start before end."""
    for name, value in (("start", start), ("end", end)):
        if value is not None:
            check_number(value, name, minimum=0.0)
    if start is not None and end is not None and start >= end:
        raise ConfigError(f"start: {start:g} s is not before `end` ({end:g} s)")


ROWS_AT_LEAST = 2  # an assessable stretch shorter than this is left unassessed
COMMON_WINDOW = 0.5  # s, the trailing window of the common thrust scale (diagnosis)
HEIGHT_SHOWN = 1.0  # m: an event's height loss the summary prints (the JSON has every one)


# The series of a core ReplayResult by formats.replay key; the smoothed ones are empty when the
# spec asked for none.
CAUSAL_SERIES = {
    replay_format.ESTIMATE_X: "x_hat",
    replay_format.ESTIMATE_D: "d_hat",
    replay_format.ESTIMATE_K: "k_hat",
    replay_format.ESTIMATE_K_STD: "k_std",
    replay_format.ESTIMATE_INNOVATION: "innovation",
    replay_format.ESTIMATE_INNOVATION_VARIANCE: "innovation_variance",
    replay_format.P: "capability",
    replay_format.RHO_FIT: "rho_fit",
    replay_format.RHO_EXACT: "rho_exact",
    replay_format.X_ERROR: "x_error",
}
SMOOTHED_SERIES = {
    replay_format.SMOOTHED_X: "x_smooth",
    replay_format.SMOOTHED_D: "d_smooth",
    replay_format.SMOOTHED_K: "k_smooth",
    replay_format.SMOOTHED_K_STD: "k_std_smooth",
    replay_format.SMOOTHED_P: "capability_smooth",
    replay_format.SMOOTHED_RHO_FIT: "rho_fit_smooth",
    replay_format.SMOOTHED_RHO_EXACT: "rho_exact_smooth",
    replay_format.SMOOTHED_X_ERROR: "x_error_smooth",
}


def result_arrays(result: Any) -> dict[str, np.ndarray]:
    """The arrays of a `_core.run_replay` result by formats.replay key (the smoothed ones only
    when it holds them)."""
    names = dict(CAUSAL_SERIES)
    if len(result.capability_smooth):
        names.update(SMOOTHED_SERIES)
    return {key: np.asarray(getattr(result, name)) for key, name in names.items()}


def _core_arrays(
    p: Plan,
    flight: FlightLog,
    f: np.ndarray,
    rows: slice,
    smooth: bool,
    walk: np.ndarray | None = None,
) -> tuple[dict, float]:
    """The C++ assessment of one assessable stretch of the clock: the arrays by formats.replay
    key and the time (s from the stretch's start) at which the estimate failed, or NaN."""
    spec = build_spec(p, flight.dt)
    spec.smooth = smooth
    # A given walk carries the commands' change inside events itself (diagnosis.change_walk)
    # and is all but closed elsewhere, where a drift at the filter's own k would go uncorrected.
    spec.follow_commands = walk is None
    part = None if walk is None else np.ascontiguousarray(walk[rows])
    result = interrupt.call(
        _core.run_replay, spec, flight.x[rows], f[rows], flight.reference[rows], part
    )
    return result_arrays(result), float(result.failure_time)


def _assess_stretches(
    p: Plan,
    flight: FlightLog,
    f: np.ndarray,
    valid: np.ndarray,
    smooth: bool = True,
    walk: np.ndarray | None = None,
) -> tuple[dict[str, np.ndarray], float | None]:
    """The core's arrays over the whole clock (NaN outside the assessable rows, which
    `valid` loses where a stretch is too short or its estimate failed) and the time the
    estimate first failed (None: never)."""
    n = len(flight.time)
    arrays: dict[str, np.ndarray] = {}
    failure = None
    for a, b in diagnosis.runs(valid):
        if b - a < ROWS_AT_LEAST:
            valid[a:b] = False
            continue
        part, failed = _core_arrays(p, flight, f, slice(a, b), smooth, walk)
        for key, values in part.items():
            if key not in arrays:
                arrays[key] = np.full((n, *values.shape[1:]), np.nan)
            arrays[key][a : a + len(values)] = values
        if len(part[replay_format.P]) < b - a:
            valid[a + len(part[replay_format.P]) : b] = False
        if failure is None and np.isfinite(failed):
            failure = float(flight.time[a] + failed)
    return arrays, failure


def assess(
    p: Plan, flight: FlightLog, causal: bool = False, reference: dict[str, Any] | None = None
) -> ReplayRun:
    """The assessment of an aligned log and its summary: the stretches outside the hover
    model (on the ground, tumbling, in free fall) are found first and left unassessed (NaN
    rows), the thrust commands are scaled by the first hover's calibration, and each
    assessable stretch is estimated on its own, so that a tumble's data reach neither the
    filter nor the smoother of the flight before it. Events and the summary come from the
    smoothed estimate, or the causal one with `causal`; the whole-flight rotor health relative
    to a healthy flight's with `reference` (reference_health)."""
    af, rule = p.config.airframe, p.config.log.events
    n = len(flight.time)
    # where the model holds is a question of the thrust the motors gave, not of what the
    # mixer asked of an output that had left it
    delivered = flight.f if flight.delivered is None else flight.delivered
    stretches = diagnosis.outside_hover_model(
        flight.time, flight.x, delivered, af.mass, af.gravity, rule
    )
    valid = diagnosis.assessable(n, stretches)
    calibration = diagnosis.hover_thrust_scale(
        flight.time, flight.x, flight.f, af.mass, af.gravity, valid, rule
    )
    f = flight.f * calibration["scale"]
    p, noise = _measurement_noise(p, flight, f, valid)
    first, _ = _assess_stretches(p, flight, f, valid, smooth=False)
    if first:
        window = int(round(COMMON_WINDOW / flight.dt))
        common = diagnosis.common_thrust_scale(first[replay_format.ESTIMATE_K], valid, window)
        f = f * common[:, None]
    arrays, failure = _assess_stretches(p, flight, f, valid)
    if arrays:
        arrays = _second_smoothed_pass(p, flight, f, valid, stretches, arrays)
    if not arrays:
        raise ConfigError(
            f"{flight.identity['file']}: no stretch of the flight window is inside the hover "
            f"model ({', '.join(sorted({s.reason for s in stretches}))} throughout)"
            + _thrust_hint(flight, af.mass, af.gravity, stretches)
        )
    arrays = {
        replay_format.MEASURED_X: flight.x,
        **arrays,
        replay_format.COMMAND_F: f,
        replay_format.SETPOINT_X: flight.reference,
        replay_format.STATUS_NAV: flight.status[:, 0],
        replay_format.STATUS_ARMING: flight.status[:, 1],
        replay_format.STATUS_SATURATION: flight.saturation,
    }
    run = ReplayRun(p, flight, arrays, {})
    run.summary = summarise(run, valid, stretches, calibration, causal, failure, reference)
    run.summary["measurement_noise"] = noise
    return run


def _second_smoothed_pass(
    p: Plan,
    flight: FlightLog,
    f: np.ndarray,
    valid: np.ndarray,
    stretches: list[diagnosis.Stretch],
    arrays: dict[str, np.ndarray],
) -> dict[str, np.ndarray]:
    """The arrays with the smoothed series replaced by a second smoothed pass whose fault walk
    is open only where the first pass's events change (docs/method.md §9.5,
    diagnosis.change_walk)."""
    rule, k = p.config.log.events, arrays[replay_format.SMOOTHED_K]
    events = diagnosis.fault_events(
        flight.time, k, arrays[replay_format.SMOOTHED_K_STD], valid, stretches, rule, True
    )
    walk = diagnosis.change_walk(flight.time, events, valid, rule, f, k, _rotor_walk(p, flight.dt))
    smoothed, _ = _assess_stretches(p, flight, f, valid.copy(), walk=walk)
    return {**arrays, **{key: v for key, v in smoothed.items() if key in SMOOTHED_SERIES}}


def _rotor_walk(p: Plan, dt: float) -> float:
    """One rotor's share of the fault walk in its thrust, N^2 per row at the log's step: the
    thrust channel's R_d over sum_i B_f[T, i]^2 (the packaged rule's f_h^2 dt)."""
    bf = p.config.airframe.B_f
    return float(per_step_tuning(p.config, dt)[1][0] / (bf[0] @ bf[0]))


NOISE_PASSES = 3  # causal passes of covariance matching when R comes from the log


def _measurement_noise(
    p: Plan, flight: FlightLog, f: np.ndarray, valid: np.ndarray
) -> tuple[Plan, dict[str, Any]]:
    """The plan with the estimator's R from the log when the config gives none: NOISE_PASSES
    causal passes, each taking R from the innovations of the last (diagnosis.measurement_noise,
    starting from the default); and what the summary says of it."""
    est = p.config.estimator
    if not est.r_from_log:
        return p, {"source": "config", "R": est.r.tolist()}
    r = est.r
    for _ in range(NOISE_PASSES):
        trial = replace(p, config=replace(p.config, estimator=replace(est, r=r)))
        arrays, _ = _assess_stretches(trial, flight, f, valid.copy(), smooth=False)
        if not arrays:
            break
        r = diagnosis.measurement_noise(
            arrays[replay_format.ESTIMATE_INNOVATION],
            arrays[replay_format.ESTIMATE_INNOVATION_VARIANCE],
            r,
            valid,
        )
    done = replace(p, config=replace(p.config, estimator=replace(est, r=r)))
    return done, {"source": "log", "R": [float(v) for v in r]}


def replay(
    path: str | Path,
    config: Config | Plan | None,
    start: float | None = None,
    end: float | None = None,
    causal: bool = False,
    reference: dict[str, Any] | None = None,
) -> ReplayRun:
    """Reads, aligns and assesses one log (a `.ulg` file or a ulog2csv folder); start/end
    (s of the log clock) replace the flight window of vehicle_land_detected; `causal`: events
    and summary from the causal (on-board) estimate instead of the smoothed one; `reference`:
    a healthy flight's whole-flight health (reference_health), to which this one's is
    relative. Without a config, the vehicle is identified from the log (quadcap.vehicle) and
    the summary's `vehicle` says what was found and assumed."""
    check_window(start, end)
    raw = flightlog.read_raw(path)
    found = vehicle.identify(path, raw=raw) if config is None else None
    if isinstance(config, Plan):
        p = config
    else:
        p = plan(found.config if found is not None else config)  # type: ignore[arg-type]
    settings = replace(p.config.log, start=start, end=end)
    commanded, outputs, check = mixer.check_outputs(raw, settings.motors, p.config)
    flight = flightlog.align(commanded, settings, p.config.airframe.f_max)
    if outputs:  # the file keeps the logged commands beside the thrust the mixer asked for
        logged = flightlog.align(raw, settings, p.config.airframe.f_max)
        flight.command, flight.delivered = logged.command, logged.f
    run = assess(p, flight, causal, reference)
    if outputs:
        smoothed = run.summary["estimate"] == "smoothed"
        d = run.arrays[replay_format.SMOOTHED_D if smoothed else replay_format.ESTIMATE_D]
        run.summary["events"], run.summary["explained_events"] = diagnosis.explained_by_outputs(
            run.summary["events"],
            outputs,
            run.time,
            d,
            run.arrays[replay_format.COMMAND_F],
            p.config.airframe.B_f,
            p.config.log.events,
        )
    run.summary["output_events"] = outputs
    run.summary["output_check"] = check
    if found is not None:
        run.summary["vehicle"] = found.summary()
    return run


def reference_health(
    path: str | Path,
    config: Config | Plan,
    start: float | None = None,
    end: float | None = None,
    causal: bool = False,
) -> dict[str, Any]:
    """The whole-flight rotor health of a healthy flight of the vehicle (docs/method.md
    §9.10), for `replay(reference=...)`: {"log": path, "rotor_health": [...]}. A flight whose
    own health has a whole-flight loss is no reference (ConfigError)."""
    run = replay(path, config, start, end, causal)
    lost = [e["rotor"] for e in run.summary["events"] if e.get("kind") == diagnosis.WHOLE_FLIGHT]
    if lost:
        raise ConfigError(
            f"reference: {path} is not a healthy flight: a whole-flight loss on rotor "
            + ", ".join(map(str, lost))
        )
    return {"log": str(path), "rotor_health": run.summary["rotor_health"]}


def summarise(
    run: ReplayRun,
    valid: np.ndarray,
    stretches: list[diagnosis.Stretch],
    calibration: dict[str, Any],
    causal: bool = False,
    failure: float | None = None,
    reference: dict[str, Any] | None = None,
) -> dict[str, Any]:
    a, flight, time = run.arrays, run.flight, run.time
    rule = run.plan.config.log.events
    smoothed = replay_format.SMOOTHED_K in a and not causal
    k = a[replay_format.SMOOTHED_K if smoothed else replay_format.ESTIMATE_K]
    k_std = a[replay_format.SMOOTHED_K_STD if smoothed else replay_format.ESTIMATE_K_STD]
    p = np.where(valid, a[replay_format.SMOOTHED_P if smoothed else replay_format.P], np.nan)
    rho_key = replay_format.SMOOTHED_RHO_EXACT if smoothed else replay_format.RHO_EXACT
    rho = np.where(valid, a[rho_key], np.nan)
    radius_key = rho_key
    if run.plan.config.assessment.capability_from != "exact":
        radius_key = replay_format.SMOOTHED_RHO_FIT if smoothed else replay_format.RHO_FIT
    error_key = replay_format.SMOOTHED_X_ERROR if smoothed else replay_format.X_ERROR
    scale = capability_scale(run.plan)  # P's per-state scales (docs/method.md §9.4)
    shortfall = diagnosis.capability_shortfall(
        time, p, run.plan.epsilon * a[radius_key], a[error_key], valid, scale
    )
    events = diagnosis.fault_events(time, k, k_std, valid, stretches, rule, smoothed)
    diagnosis.height_lost(events, time, a[replay_format.MEASURED_X])
    if k.shape[1] > 4:
        d = a[replay_format.SMOOTHED_D if smoothed else replay_format.ESTIMATE_D]
        f = a[replay_format.COMMAND_F]
        diagnosis.explain_events(events, time, d, f, run.plan.config.airframe.B_f, rule)
    health, steady = _whole_flight_health(run, valid, events, smoothed, reference)
    events = sorted(
        events + diagnosis.whole_flight_events(health, time, steady),
        key=lambda e: (e["onset"], e["rotor"]),
    )
    lost = next((s for s in stretches if s.reason not in diagnosis.ON_GROUND and s.start > 0), None)
    last = stretches[-1] if stretches else None
    landed = None
    if last is not None and last.reason in diagnosis.ON_GROUND:
        landed = last if last.stop == len(time) and last.start > 0 else None
    return {
        "log": flight.identity,
        "airframe": run.plan.config.airframe.name,
        "window": [float(time[0]), float(time[-1])],
        "window_source": flight.window_source,
        "dt": flight.dt,
        "rate_topic": flight.rate_topic,
        "command_topic": flight.command_topic,
        "thrust": flight.thrust_info,
        "thrust_scale": calibration,
        "reference": _reference_used(flight, valid),
        "estimate": "smoothed" if smoothed else "causal",
        "epsilon": run.plan.epsilon,
        "epsilon_source": run.plan.epsilon_source,
        "outside_hover_model": [
            [float(time[s.start]), float(time[s.stop - 1]), s.reason] for s in stretches
        ],
        "control_lost": None
        if lost is None
        else {"time": float(time[lost.start]), "reason": lost.reason},
        "touchdown": None
        if landed is None or landed.contact is None
        else float(time[landed.contact]),
        "events": events,
        "autopilot_messages": flight.messages,
        "capability_min": float(np.nanmin(p)) if shortfall else None,
        "capability_min_time": shortfall["time"] if shortfall else float(time[0]),
        "capability_shortfall": shortfall,
        "rho_hat_exact_min": float(np.nanmin(rho)) if np.isfinite(rho).any() else None,
        "hover_infeasible": intervals(time, rho <= 0.0),
        "estimate_failure_time": failure,
        "rotor_health": health,
        "rotor_health_reference": None if reference is None else reference["log"],
    }


def _whole_flight_health(
    run: ReplayRun,
    valid: np.ndarray,
    events: list[dict[str, Any]],
    smoothed: bool,
    reference: dict[str, Any] | None,
) -> tuple[list[dict[str, Any]], np.ndarray]:
    """Each rotor's health over the flight's steady rows, and those rows (docs/method.md
    §9.10; diagnosis.rotor_health), relative to `reference`'s when given."""
    a, cfg = run.arrays, run.plan.config
    af, rule, f = cfg.airframe, cfg.log.events, a[replay_format.COMMAND_F]
    steady = diagnosis.steady_rows(
        run.time, a[replay_format.MEASURED_X], f, valid, events, rule, af.f_max,
        cfg.estimator.guard,
    )  # fmt: skip
    d = a[replay_format.SMOOTHED_D if smoothed else replay_format.ESTIMATE_D]
    health = diagnosis.rotor_health(run.time, d, f, af.B_f, steady, rule.z)
    if reference is not None:
        health = diagnosis.relative_health(health, reference["rotor_health"], af.B_f, rule.z)
    return health, steady


CLIMB_SEEN = 2.0  # m: a logged height range beyond this is a flight, whatever the force says


def _thrust_hint(
    flight: FlightLog, mass: float, gravity: float, stretches: list[diagnosis.Stretch]
) -> str:
    """When a log that climbed reads as on the ground throughout, the ground test's force
    balance is what failed: the commanded thrust as a share of the weight (the config's thrust
    curve and mass against the log), for the error message; else ""."""
    h = flight.x[:, 3]
    if any(s.reason != diagnosis.GROUND for s in stretches) or np.ptp(h) <= CLIMB_SEEN:
        return ""
    share = float(np.median(diagnosis.lift(flight.x, flight.f))) / (mass * gravity)
    return (
        f", though its height spans {np.ptp(h):.1f} m: the commanded thrust is "
        f"{100 * share:.0f} % of the weight at the median; check the thrust curve (log.thrust) "
        "and airframe.mass against this vehicle"
    )


def _reference_used(flight: FlightLog, valid: np.ndarray) -> str:
    """Which x_ref P was taken against (docs/method.md §9.4)."""
    states = np.isfinite(flight.reference[valid]).any(axis=0)
    if not states.any():
        return "level flight"
    names = ", ".join(name for name, logged in zip(STATES, states, strict=True) if logged)
    return f"logged set-points ({names}), else level flight"


def format_summary(summary: dict[str, Any]) -> str:
    log = summary["log"]
    w = summary["window"]
    scale = summary["thrust_scale"]
    lines = [
        f"{log['file']}: {summary['airframe']}, {w[1] - w[0]:.1f} s "
        f"([{w[0]:.2f}, {w[1]:.2f}] s of the log clock, {summary['window_source']}), "
        f"{1 / summary['dt']:.0f} Hz, {summary['estimate']} estimate",
        f"  thrust scale            {scale['scale']:.3f} ({scale['source']}"
        + (f" {scale['window'][0]:.1f}-{scale['window'][1]:.1f} s)" if "window" in scale else ")"),
        f"  P against               {summary['reference']}",
    ]
    noise = summary.get("measurement_noise", {})
    if noise.get("source") == "log":
        sd = ", ".join(f"{v:.2g}" for v in np.sqrt(noise["R"]))
        lines.append(f"  measurement noise (sd)  from the log: {sd}")
    if not summary["events"]:
        lines.append("  no fault events")
    for e in summary["events"]:
        if e.get("kind") == diagnosis.WHOLE_FLIGHT:
            lines.append(
                f"  rotor {e['rotor']}: whole-flight loss, health {e['health']:.2f} "
                f"[{e['health_low']:.2f}, {e['health_high']:.2f}] over the steady flight "
                "(beyond its scatter and what the CG can do)"
            )
            continue
        end = "still active at the end" if e["end"] is None else f"to {e['end']:.2f} s"
        lines.append(
            f"  rotor {e['rotor']}: from {e['onset']:.2f} s {end} ({e['ended']}), health "
            f"{e['health']:.2f} [{e['health_low']:.2f}, {e['health_high']:.2f}]"
        )
        if e.get("height_lost", 0.0) >= HEIGHT_SHOWN:
            low = e["lowest"]
            lines.append(
                f"    height lost {e['height_lost']:.1f} m, to {low['h']:.1f} m at "
                f"{low['time']:.2f} s, sinking at up to {e['sink_rate']:.1f} m/s"
            )
        sets = e.get("explained_by", [])
        if len(sets) > 1:
            named = " or ".join("+".join(map(str, s)) for s in sets)
            lines.append(f"    the data cannot tell rotors {named} apart")
    lines.extend(rotor_health_lines(summary))
    for e in summary.get("output_events", []):
        lines.append(f"  {e['text']}")
    for e in summary.get("explained_events", []):
        gone = " and ".join(map(str, e["explained_by_outputs"]))
        lines.append(
            f"  rotor {e['rotor']}: health {e['health']:.2f} from {e['onset']:.2f} s, explained "
            f"by the output of rotor {gone} leaving the mixer (not a fault of its own)"
        )
    shown = [m for m in summary.get("autopilot_messages", []) if worth_showing(m)]
    for m in shown:
        lines.append(f"  autopilot at {m['time']:.2f} s: {m['text']}")
    lost, landed = summary["control_lost"], summary["touchdown"]
    if lost is not None:
        lines.append(f"  control lost at {lost['time']:.2f} s ({lost['reason']}): no health after")
    if landed is not None:
        lines.append(f"  touch-down at {landed:.2f} s")
    infeasible = summary["hover_infeasible"]
    total = sum(b - a for a, b in infeasible)
    rho, p_min = summary["rho_hat_exact_min"], summary["capability_min"]
    lines.append(
        f"  capability P min        {'n/a' if p_min is None else f'{p_min:.3f}'} at "
        f"{summary['capability_min_time']:.2f} s"
    )
    short = summary.get("capability_shortfall")
    if short is not None:
        lines.extend(f"    {line}" for line in shortfall_lines(short))
    lines.append(f"  rho_hat (exact) min     {'n/a' if rho is None else f'{rho:.4f}'}")
    lines.append(
        f"  hover infeasible        {total:.2f} s in {len(infeasible)} "
        + ("interval" if len(infeasible) == 1 else "intervals")
        + (f" (first at {infeasible[0][0]:.2f} s)" if infeasible else "")
    )
    return "\n".join(lines)


def rotor_health_lines(summary: dict[str, Any]) -> list[str]:
    """What the summary says of each rotor's whole-flight health (docs/method.md §9.10); none
    for a summary written before it."""
    health = summary.get("rotor_health")
    if not health:
        return []
    first, ref = health[0], summary.get("rotor_health_reference")
    basis = (
        f"relative to {ref}, the CG moving up to {100 * first['cg_offset']:g} % of the rotor "
        "distance between flights"
        if ref
        else f"a CG up to {100 * first['cg_offset']:g} % of the rotor distance off the middle"
    )
    lines = [
        f"  rotor health            over {first['steady_s']:.1f} s of steady flight "
        f"({first['blocks']} blocks; interval: -+z sigma of the blocks, {basis})"
    ]
    for h in health:
        if h["health"] is None:
            lines.append(f"    rotor {h['rotor']}  n/a (no steady flight)")
            continue
        span = (
            "no interval (too little steady flight)"
            if h["low"] is None
            else f"[{h['low']:.2f}, {h['high']:.2f}]"
        )
        lines.append(f"    rotor {h['rotor']}  {h['health']:.3f} {span}")
    return lines


# What of the autopilot's own messages the summary prints beside quadcap's events: its own
# fault and crash reports (ArduCopter's "Potential Thrust Loss", "Yaw Imbalance", crash and
# failsafe texts, its error records) and mode changes; the JSON keeps every message.
AUTOPILOT_WORDS = ("thrust loss", "imbalance", "crash", "failsafe", "hit ground", "lost", "fail")


def worth_showing(message: dict[str, Any]) -> bool:
    """Whether the summary and the report show one of the autopilot's messages."""
    text = str(message.get("text", "")).lower()
    return message.get("source") in ("ERR", "MODE") or any(w in text for w in AUTOPILOT_WORDS)


def shortfall_lines(short: dict[str, Any]) -> list[str]:
    """What the summary says of why P is least where it is, and of the time P is 0 by cause
    (diagnosis.capability_shortfall)."""
    big = short["largest"]
    lines = [
        f"no margin there: epsilon rho_hat {short['radius']:.3f} (no thrusts keep hover "
        "recoverable at the estimated health)"
        if short["cause"] == "margin"
        else f"the state {short['state_error']:.2f} from its reference (largest: "
        f"{big['state']} {big['error']:+.2f} {big['unit']}), "
        + ("outside" if short["cause"] == "state" else "inside")
        + f" the ball of radius epsilon rho_hat {short['radius']:.2f}"
    ]
    zero = short["zero_s"]
    if zero["state"] + zero["margin"] > 0.0:
        lines.append(
            f"P = 0 for {zero['state'] + zero['margin']:.2f} s: {zero['state']:.2f} s with the "
            f"state outside the ball, {zero['margin']:.2f} s with no margin"
        )
    return lines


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
    for path in logs:
        reads(path)
    return logs


def replay_one(
    path: str | Path,
    p: Plan | None,
    start: float | None,
    end: float | None,
    output: str | Path,
    causal: bool = False,
    reference: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Replays one log and writes its results file; the row of the summary table, with the
    error (one line) instead when the log cannot be assessed. Runs in a worker process or on a
    Dask worker (which must see the log's path)."""
    try:
        run = replay(path, p, start, end, causal, reference)
        write_results(run, output)
    except Exception as exc:  # any failure of one log is its row; the others go on
        return error_row(path, exc)
    return {"log": str(path), "status": "ok", "output": str(output), "summary": run.summary}


def error_row(path: str | Path, exc: BaseException | str) -> dict[str, Any]:
    """The table row of a log that failed: the error in one line. A ConfigError or a core
    argument check names the log already; an I/O error names its file; anything else (out of
    memory, a bug, a worker that died) is named with the log."""
    if isinstance(exc, str):
        text = f"{path}: {exc}"
    elif isinstance(exc, ValueError):
        text = str(exc)
    elif isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.filename or path}: {exc.strerror}"
    elif isinstance(exc, MemoryError):
        text = f"{path}: out of memory ({exc or 'no detail'})"
    else:
        text = f"{path}: {type(exc).__name__}: {exc}"
    line = text.splitlines()[0] if text else str(path)
    line = line if len(line) <= 300 else line[:297] + "..."
    return {"log": str(path), "status": "error", "error": line, "output": None}


def replay_many(
    logs: list[Path],
    p: Plan | None,
    outputs: list[Path],
    start: float | None = None,
    end: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
    causal: bool = False,
    reference: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Rows of `replay_one` for every log (in order): on `workers` processes (default: every
    core), or as one task per log on the Dask cluster at `scheduler`. progress(1) is called as
    each log's row comes in. Whatever happens to one log (an error, a worker killed, a Dask
    task lost) is its row; the others go on."""
    check_window(start, end)
    jobs = list(zip(logs, outputs, strict=True))

    def collect(waits: list[Callable[[], dict[str, Any]]]) -> list[dict[str, Any]]:
        rows = []
        for (log, _), wait in zip(jobs, waits, strict=True):  # in order, each as it completes
            try:
                rows.append(wait())
            except Exception as exc:  # a lost Dask task, a worker that died
                rows.append(error_row(log, exc))
            if progress is not None:
                progress(1)
        return rows

    if scheduler is not None:
        client = cluster.connect(scheduler)
        try:
            return collect(
                [
                    client.submit(
                        replay_one,
                        str(log),
                        p,
                        start,
                        end,
                        str(out),
                        causal,
                        reference,
                        pure=False,
                    ).result
                    for log, out in jobs
                ]
            )
        finally:
            client.close()
    count = min(len(logs), workers or os.cpu_count() or 1)
    if count <= 1:
        return collect(
            [
                functools.partial(replay_one, log, p, start, end, out, causal, reference)
                for log, out in jobs
            ]
        )
    jobs_args = [(log, p, start, end, out, causal, reference) for log, out in jobs]
    return _in_processes(jobs_args, count, progress)


def _worker(send: Any, args: tuple) -> None:
    """A worker process: one log's row, sent to the command."""
    interrupt.worker()
    send.send(replay_one(*args))
    send.close()


def _in_processes(
    jobs: list[tuple], count: int, progress: Callable[[int], None] | None
) -> list[dict[str, Any]]:
    """`replay_one(*job)` for each job, in a process of its own, `count` at a time: a worker
    that dies (killed, out of memory, a crash in C++) is its log's error row. Interrupted, the
    command stops its workers at once (a log's C++ loop cannot be left otherwise); what they had
    written is removed (formats.hdf5.together)."""
    context = multiprocessing.get_context()
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    waiting = list(range(len(jobs)))
    running: dict[Any, tuple[int, Any]] = {}  # receiving end -> (job, process)
    try:
        while waiting or running:
            while waiting and len(running) < count:
                i = waiting.pop(0)
                receive, send = context.Pipe(duplex=False)
                # A signal during the fork is held: raised in the fork hooks it would be
                # swallowed ("Exception ignored").
                with interrupt.deferred():  # and one started is one stopped if interrupted
                    process = context.Process(target=_worker, args=(send, jobs[i]), daemon=True)
                    process.start()
                    running[receive] = (i, process)
                send.close()
            for ready in cast(
                "list[Connection]", multiprocessing.connection.wait(list(running), interrupt.POLL)
            ):
                i, process = running.pop(ready)
                try:
                    rows[i] = ready.recv()
                except (EOFError, OSError):  # it died before sending its row
                    process.join()
                    rows[i] = error_row(jobs[i][0], _death(process.exitcode))
                ready.close()
                process.join()
                if progress is not None:
                    progress(1)
    except BaseException:
        for _, process in running.values():
            process.terminate()
        for _, process in running.values():
            process.join()
        raise
    return [row for row in rows if row is not None]


def _death(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"its worker process was killed ({name}); nothing was written for it"
    return f"its worker process ended (exit code {code}) without a result"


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
    if output:
        check_name(output, "output")
    if len(logs) == 1 and not (output and Path(output).is_dir()):
        result = check_output(Path(output or f"{names[0]}.h5"), "output", force)
        table = check_output(result.with_name(f"{result.stem}-events.csv"), "events table", force)
        check_output(health_table(table), "rotor health table", force)
        return [result], table
    folder = Path(output) if output else Path.cwd()
    if not folder.is_dir():
        raise ConfigError(f"output: {folder} is not a folder (several logs)")
    results = [check_output(folder / f"{n}.h5", "output", force) for n in names]
    table = check_output(folder / EVENTS_TABLE, "events table", force)
    check_output(health_table(table), "rotor health table", force)
    return results, table


def health_table(table: Path) -> Path:
    """The whole-flight rotor health table beside an events table: rotor-health.csv beside
    events.csv, <stem>-rotor-health.csv beside <stem>-events.csv."""
    name = table.name.removesuffix("events.csv") + "rotor-health.csv"
    return table.with_name(name)


def replay_logs(
    logs: list[Path],
    config: Config | None,
    outputs: list[Path],
    table: Path,
    start: float | None = None,
    end: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
    causal: bool = False,
    reference: str | Path | None = None,
) -> list[dict[str, Any]]:
    """`quadcap replay`: every log's results file, the events table of all of them and its
    companion of whole-flight rotor health (health_table); the rows of that table. With
    `reference` (a healthy log of the same vehicle) the health is relative to its own. A
    single local log's error is raised (nothing is written); with several,
    a bad log is a row with its error and does not stop the others. progress(1) per log."""
    cluster.check_local(workers, scheduler)
    check_window(start, end)
    p = None if config is None else plan(config)  # None: each log's vehicle from the log
    health = health_table(table)
    ref = None
    if reference is not None:
        own = p if p is not None else plan(vehicle.config_for(reference))
        ref = reference_health(reference, own, start, end, causal)
    if len(logs) > 1 or scheduler is not None:
        with together():  # every results file and the events table appear together
            files = [staged(out) for out in outputs]
            rows = replay_many(
                logs, p, files, start, end, workers, scheduler, progress, causal, ref
            )
            for row, file, out in zip(rows, files, outputs, strict=True):
                if row["output"] is not None:
                    row["output"] = str(out)
                else:  # an error writing names the results file, not its staged name
                    row["error"] = row["error"].replace(str(file), str(out))
            replay_format.write_events(table, rows)
            replay_format.write_rotor_health(health, rows)
        return rows
    with together():  # the results file and its events table appear together
        run = replay(logs[0], p, start, end, causal, ref)
        write_results(run, outputs[0])
        rows = [
            {"log": str(logs[0]), "status": "ok", "output": str(outputs[0]), "summary": run.summary}
        ]
        replay_format.write_events(table, rows)
        replay_format.write_rotor_health(health, rows)
    if progress is not None:
        progress(1)
    return rows
