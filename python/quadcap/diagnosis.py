"""Fault diagnosis of a recorded flight, on arrays: where the hover model holds (the vehicle is
airborne and under control), the thrust scale of the log's own healthy hover, fault events
from each rotor's health and its uncertainty, and why the capability P fell (docs/method.md
§9.5-9.7).

Everything here is vectorised NumPy on the log's clock; the estimation itself (the fault EKF,
its smoother and the health fit) is the C++ core's (quadcap.replay calls it per assessable
stretch).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter1d, median_filter, minimum_filter1d
from scipy.optimize import linprog

from quadcap.airframe import STATE_UNITS, STATES
from quadcap.config import EventRule
from quadcap.schema import ConfigError

GROUND, NEAR_GROUND = "on the ground", "near the ground"
ATTITUDE, FREE_FALL, SPINNING = "attitude", "free fall", "spinning"
ON_GROUND = (GROUND, NEAR_GROUND)


@dataclass(frozen=True)
class Stretch:
    """Rows [start, stop) of the clock and why the hover model does not hold there; contact:
    the first row at which the ground carries the vehicle, if it does inside the stretch."""

    start: int
    stop: int
    reason: str
    contact: int | None = None


def _moving_mean(values: np.ndarray, width: int) -> np.ndarray:
    """Centred moving mean over `width` rows (shorter at the ends), along the first axis."""
    width = max(1, width)
    pad = np.concatenate([np.zeros((1, *values.shape[1:])), np.cumsum(values, axis=0)])
    n = len(values)
    lo = np.clip(np.arange(n) - width // 2, 0, n)
    hi = np.clip(np.arange(n) + (width - width // 2), 0, n)
    return (pad[hi] - pad[lo]) / (hi - lo).reshape(-1, *([1] * (values.ndim - 1)))


def lift(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The vertical component of the commanded rotor thrust, N, per row: cos phi cos theta
    times the sum of the thrusts f (N x m) at the states x."""
    return np.cos(x[:, 0]) * np.cos(x[:, 1]) * f.sum(axis=1)


def vertical_force(
    time: np.ndarray, x: np.ndarray, f: np.ndarray, mass: float, gravity: float, window: float
) -> tuple[np.ndarray, np.ndarray]:
    """(vertical acceleration m/s^2, upward force excess as a fraction of the weight), both
    averaged over `window` s: the excess is m (a + g) minus the vertical component of the
    commanded rotor thrust, so it is about 0 in flight, near 1 on the ground with the motors
    idle (the ground carries the weight), and near -1 in free fall with the motors driven."""
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 1.0
    width = int(round(window / dt)) or 1
    half = 0.5 * width * dt
    v = x[:, 7]
    a = (np.interp(time + half, time, v) - np.interp(time - half, time, v)) / (2 * half)
    excess = (mass * (a + gravity) - _moving_mean(lift(x, f), width)) / (mass * gravity)
    return a, excess


def outside_hover_model(
    time: np.ndarray,
    x: np.ndarray,
    f: np.ndarray,
    mass: float,
    gravity: float,
    rule: EventRule,
) -> list[Stretch]:
    """The stretches where the hover model does not hold, in time order: on the ground (the
    upward force exceeds the commanded thrust by `rule.ground_force` of the weight: the ground
    carries the vehicle), attitude beyond `rule.attitude_limit` (tumbling), a yaw rate beyond
    `rule.yaw_rate_limit` over `rule.window` (spinning: more than either autopilot commands,
    the vehicle has lost yaw control, and the hover model's yaw moment misses the spin's
    drag), free fall
    (vertical acceleration below -`rule.free_fall` g, with the force short of the commanded
    thrust by `rule.ground_force` of the weight: an autopilot that cuts the thrust to brake a
    climb falls as it asks and is not out of control), or near the ground (where ground effect
    raises the thrust: the rows next to a stretch on the ground, before and after it without a
    break, below `rule.ground_effect` m above that stretch's own ground level, its median
    height; a logged height drifts by metres over a flight, so each contact has its own; no
    such test in a log that never sits on the ground). Stretches closer than `rule.regain` s
    merge: the vehicle counts as back under control only after that long inside every limit.
    A merged stretch keeps the reason it started with and the first row on the ground."""
    if len(time) == 0:
        return []
    a, excess = vertical_force(time, x, f, mass, gravity, rule.window)
    limit = np.radians(rule.attitude_limit)
    reasons = np.full(len(time), "", dtype=object)
    reasons[excess > rule.ground_force] = GROUND  # tilted thrust looks like ground: last word
    # falling, and by more than the commands explain (the mirror of the ground test)
    falling = (a < -rule.free_fall * gravity) & (excess < -rule.ground_force)
    reasons[falling] = FREE_FALL  # to the attitude
    reasons[(np.abs(x[:, 0]) > limit) | (np.abs(x[:, 1]) > limit)] = ATTITUDE
    free = reasons == ""
    for a0, b0 in runs(reasons == GROUND):
        level = float(np.median(x[a0:b0, 3]))
        for c, d in runs(free & (x[:, 3] < level + rule.ground_effect)):
            if d == a0 or c == b0:  # the approach to this contact, or the climb away from it
                reasons[c:d] = NEAR_GROUND
    # A spin is sustained: the yaw rate averaged over rule.window. On or near the ground it is
    # the ground's (a vehicle yawed round at its touch-down, as the shared PX4 log's 0.8 s from
    # -1100 deg/s), not a loss of control.
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 1.0
    spin = _moving_mean(np.abs(x[:, 6]), int(round(rule.window / dt)))
    reasons[(spin > np.radians(rule.yaw_rate_limit)) & (reasons == "")] = SPINNING
    stretches: list[Stretch] = []
    for a0, b0 in runs(reasons != ""):
        on = np.flatnonzero(reasons[a0:b0] == GROUND)
        contact = int(a0 + on[0]) if on.size else None
        if stretches and time[a0] - time[stretches[-1].stop - 1] < rule.regain:
            last = stretches[-1]
            contact = last.contact if last.contact is not None else contact
            stretches[-1] = Stretch(last.start, b0, last.reason, contact)
        else:
            stretches.append(Stretch(a0, b0, str(reasons[a0]), contact))
    return stretches


def assessable(n: int, stretches: list[Stretch]) -> np.ndarray:
    """Mask of the rows inside the hover model."""
    mask = np.ones(n, dtype=bool)
    for s in stretches:
        mask[s.start : s.stop] = False
    return mask


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return list(
        zip(
            np.flatnonzero(edges == 1).tolist(),
            np.flatnonzero(edges == -1).tolist(),
            strict=True,
        )
    )


def hover_thrust_scale(
    time: np.ndarray,
    x: np.ndarray,
    f: np.ndarray,
    mass: float,
    gravity: float,
    valid: np.ndarray,
    rule: EventRule,
) -> dict[str, Any]:
    """The thrust scale of the log's own first healthy hover: the median over the first
    `rule.calibration` s of near-hover rows (inside the hover model, so out of ground effect,
    |v_h| < 0.5 m/s, tilt below 10 deg) of m (a + g) / (cos phi cos theta
    sum f), the force the vehicle needed over the force the thrust curve gives. The first
    hover is taken because a later fault makes the autopilot command more thrust than the
    healthy rotors would need. {"scale": 1.0} and no window when the log has no such hover
    or calibration is off."""
    if rule.calibration <= 0:
        return {"scale": 1.0, "source": "off"}
    a, _ = vertical_force(time, x, f, mass, gravity, rule.window)
    tilt = np.radians(10.0)
    up = lift(x, f)
    hover = (
        valid
        & (np.abs(x[:, 7]) < 0.5)
        & (np.abs(x[:, 0]) < tilt)
        & (np.abs(x[:, 1]) < tilt)
        & (up > 0.5 * mass * gravity)
    )
    rows = np.flatnonzero(hover)
    if rows.size == 0:
        return {"scale": 1.0, "source": "no hover in the log"}
    rows = rows[time[rows] < time[rows[0]] + rule.calibration]
    scale = float(np.median(mass * (a[rows] + gravity) / up[rows]))
    return {
        "scale": scale,
        "source": "first hover",
        "window": [float(time[rows[0]]), float(time[rows[-1]])],
        "rows": int(rows.size),
    }


def common_thrust_scale(k: np.ndarray, valid: np.ndarray, rows: int) -> np.ndarray:
    """The thrust scale all rotors share at each row (model error: climb inflow and drag, a
    battery sagging, a curve off by a few per cent), from a first estimate of their health k:
    the upper median over the rotors (the ceil(m/2)-th largest k, which a fault of fewer than
    half the rotors does not move), then the median of the last `rows` rows (a common drop
    must last that long, a rotor's transient does not). 1 outside the assessable rows."""
    m = k.shape[1]
    upper = np.sort(np.nan_to_num(k, nan=1.0), axis=1)[:, m - (m + 1) // 2]
    upper[~valid] = 1.0
    rows = max(1, rows) | 1  # odd: a trailing window of exactly `rows` rows
    return median_filter(upper, size=rows, origin=(rows - 1) // 2, mode="nearest")


# ---------------------------------------------------------------- events


def healthy_scatter(k: np.ndarray, valid: np.ndarray) -> float:
    """The log's own scatter of a healthy rotor's health about 1 that the filter's covariance
    does not know (model error): from the upper quartile of the loss 1 - k over every rotor's
    assessable rows, q75 / 0.674, the standard deviation of a normal error whose half above
    1 the health fit clips. Faults, a minority of rotor-time, barely move the quartile."""
    loss = (1.0 - k)[valid]
    loss = loss[np.isfinite(loss)]
    if loss.size == 0:
        return 0.0
    return float(np.quantile(loss, 0.75) / 0.674)


CUSUM_WINDOW = 1024  # rows the CUSUM's vector form takes at a time (_cusum_events)


def _cusum_events(
    time: np.ndarray, loss: np.ndarray, sigma: np.ndarray, ok: np.ndarray, rule: EventRule
) -> list[tuple[int, int, bool, int, int | None]]:
    """(onset row, end row, still active, row the onset was detected at, row the end was
    detected at or None) of one rotor's events by a two-sided CUSUM in time units
    (fault_events); `ok` False rows break the data: an event active there stays open with
    that row as its end.

    Page's recursion g_i = max(0, g_i-1 + c_i) in closed form, a window of rows at a time:
    with G the running sum of the increments from the window's start g, g_i = G_i - min(0,
    min_j<=i G_j), zero exactly where the evidence was reset. A window ends at the first
    crossing of `evidence` (the detector changes state there) or is carried whole into the
    next, so each row is summed once and each change costs at most one window."""
    weight = np.diff(time, append=time[-1]) / sigma
    ref = 0.5 * rule.min_loss
    events: list[tuple[int, int, bool, int, int | None]] = []
    for start, stop in runs(ok):
        i, g, zero, active = start, 0.0, start, False
        onset, alarm, total, count = start, start, 0.0, 0  # of the active event
        while i < stop:
            rows = slice(i, min(i + CUSUM_WINDOW, stop))
            li = loss[rows]
            if active:  # evidence of a return below half the level (the mean loss so far)
                totals = total + np.cumsum(li)
                counts = count + np.arange(1, len(li) + 1)
                step = 0.5 * totals / counts - li
            else:  # evidence of a loss above min_loss / 2
                step = li - ref
            run = g + np.cumsum(step * weight[rows])
            evidence = run - np.minimum.accumulate(np.minimum(run, 0.0))
            crossed = np.flatnonzero(evidence > rule.evidence)
            last = int(crossed[0]) if crossed.size else len(li) - 1
            resets = np.flatnonzero(evidence[: last + 1] <= 0.0)
            if resets.size:
                zero = i + int(resets[-1]) + 1
            if not crossed.size:
                g = float(evidence[-1])
                if active:
                    total, count = float(totals[-1]), int(counts[-1])
                i = rows.stop
                continue
            row = i + last
            if active:
                events.append((onset, zero, False, alarm, row))
            else:
                onset, alarm = zero, row
                total, count = float(loss[onset : row + 1].sum()), row + 1 - onset
            active, g, zero, i = not active, 0.0, row + 1, row + 1
        if active:
            events.append((onset, stop, True, alarm, None))
    return events


def _half_loss_crossings(
    loss: np.ndarray, a: int, b: int, open_: bool, half: float
) -> tuple[int, int]:
    """The first row of [a, b) with loss >= half, and for a recovery (not open_) the first row
    at or after b with loss < half (fault_events, centred)."""
    above = np.flatnonzero(loss[a:b] >= half)
    onset = a + int(above[0]) if above.size else a
    if open_:
        return onset, b
    below = np.flatnonzero(~(loss[b:] >= half))
    return onset, b + int(below[0]) if below.size else b


def fault_events(
    time: np.ndarray,
    k: np.ndarray,
    k_std: np.ndarray,
    valid: np.ndarray,
    stretches: list[Stretch],
    rule: EventRule,
    centred: bool = False,
) -> list[dict[str, Any]]:
    """Fault events of each rotor (1-based) in onset order, from its health k and standard
    deviation k_std (NaN: no information) on the assessable rows (`valid`).

    The rule (docs/method.md §9.5) is Page's two-sided CUSUM on the loss 1 - k, normalised by
    sigma = sqrt(k_std^2 + s^2), s the log's healthy scatter (`healthy_scatter`), and summed
    in time so that the log's rate does not change it: the evidence of a fault grows by
    (loss - min_loss / 2) / sigma per second and starts an event when it exceeds `evidence`;
    the onset is the CUSUM's change-point estimate, the last row at which the evidence was
    zero. Inside an event the evidence of a return grows by (level / 2 - loss) / sigma per
    second, level the mean loss so far; the end is again the last row where it was zero. The
    health is the median k over the event, its interval that -+ z times the median sigma. An
    event ends "recovered" inside the data, "control lost" or "landed" where the hover model
    stops holding while it is active, "log ended" at the end of the data. `detected` and
    `end_detected` are the times the evidence crossed `evidence`: when a detector running on
    board with this k would have raised the onset and the end (None: not in the data). Of a
    smoothed k, which has seen the whole log, they are not an on-board reaction time: the
    causal estimate's are.

    `centred`: k is a smoothed estimate, which sees a step from both sides and so spreads it
    over a kernel centred on the step, where a causal one starts to respond at the step. The
    CUSUM change point is where the response starts, so for a smoothed k it leads the step by
    half the kernel; the onset and the end of a recovery are then the rows where the loss
    crosses half the event's loss (the median), the centre of the spread step."""
    m = k.shape[1]
    scale = healthy_scatter(k, valid)
    sigma = np.sqrt(np.nan_to_num(k_std, nan=np.inf) ** 2 + scale**2)
    stop_reason = {s.start: s.reason for s in stretches}
    events: list[dict[str, Any]] = []
    for rotor in range(m):
        loss = 1.0 - k[:, rotor]
        ok = valid & np.isfinite(loss)
        for a, b, open_, alarm, end_alarm in _cusum_events(time, loss, sigma[:, rotor], ok, rule):
            health = float(np.median(k[a:b, rotor]))
            half = rule.z * float(np.median(sigma[a:b, rotor]))
            if centred:
                a, b = _half_loss_crossings(loss, a, b, open_, 0.5 * (1.0 - health))
            if not open_:
                ended, end = "recovered", float(time[b])
            elif b in stop_reason:
                ended = "landed" if stop_reason[b] in ON_GROUND else "control lost"
                end = float(time[b])
            else:
                ended, end = "log ended", None
            events.append(
                {
                    "rotor": rotor + 1,
                    "onset": float(time[a]),
                    "end": end,
                    "ended": ended,
                    "health": health,
                    "health_low": max(0.0, health - half),
                    "health_high": min(1.0, health + half),
                    "detected": float(time[alarm]),
                    "end_detected": None if end_alarm is None else float(time[end_alarm]),
                }
            )
    return sorted(events, key=lambda e: (e["onset"], e["rotor"]))


SEGMENT_WALK = 1e-4  # of a rotor's walk between its change points: 1 % of its sd


def change_walk(
    time: np.ndarray,
    events: list[dict[str, Any]],
    valid: np.ndarray,
    rule: EventRule,
    f: np.ndarray,
    k: np.ndarray,
    rotor_walk: float,
) -> np.ndarray:
    """Per-row, per-rotor factors on the fault walk for the second smoothed pass
    (docs/method.md §9.5; _core.run_replay's `walk`), from the first pass's events and health
    k and the commands f (N x m):
    - 1 for a rotor within rule.evidence / 2 s of its events' onsets and ends;
    - at the first row of each assessable stretch, where the filter starts from d = 0, the
      walk of rule.evidence s at once for every rotor (the uncertainty of the starting d,
      without a second in which every rotor may move: the smoother has the rows after it);
    - inside a rotor's event, what its commands ask for: the filter's d is the lost thrust
      (1 - k) f_c, which moves as f_c moves even at a constant health, so the factor is the
      squared change of (1 - k) f_c over rule.evidence s (the range of f_c there times the
      loss) over the walk's variance in that time, rotor_walk (N^2 per row) times its rows;
    - SEGMENT_WALK elsewhere, and at least that everywhere.
    A rotor's health is then constant between its change points up to a slow walk, and only
    the rotor that changes moves there, so that the smoother averages every level over its
    segment instead of over the detection walk's second."""
    n, m = f.shape
    rows = max(1, int(round(rule.evidence / float(np.median(np.diff(time))))) if n > 1 else 1)
    spread = maximum_filter1d(f, rows, axis=0) - minimum_filter1d(f, rows, axis=0)
    loss = np.clip(1.0 - np.nan_to_num(k, nan=1.0), 0.0, 1.0)
    follow = np.clip((loss * spread) ** 2 / (rotor_walk * rows), SEGMENT_WALK, 1.0)
    walk = np.full((n, m), SEGMENT_WALK)
    half = 0.5 * rule.evidence
    for e in events:
        j, end = e["rotor"] - 1, time[-1] if e["end"] is None else e["end"]
        inside = (time >= e["onset"]) & (time <= end)
        walk[inside, j] = follow[inside, j]
        for t in (e["onset"], e["end"]):
            if t is not None:
                walk[(time >= t - half) & (time <= t + half), j] = 1.0
    for a, _ in runs(valid):
        walk[a] = max(walk[a].max(), float(rows))  # the start: a second's walk at once
    return walk


def measurement_noise(
    innovation: np.ndarray, innovation_variance: np.ndarray, r: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """The measurement variance per state that the innovations of a filter run with variance r
    imply (covariance matching, docs/method.md §9.8): E[nu^2] = P_prior + R, so R is the mean
    of nu^2 - (S - r) over the assessable rows, S = P_prior + r the variance the filter
    expected. Floored at 1 % of the mean nu^2 (a filter whose prior alone exceeds the
    innovations would otherwise get a negative variance)."""
    rows = valid & np.all(np.isfinite(innovation), axis=1)
    nu2 = innovation[rows] ** 2
    prior = innovation_variance[rows] - r
    return np.maximum(np.mean(nu2 - prior, axis=0), 0.01 * np.mean(nu2, axis=0))


def sparsest_explanations(
    a: np.ndarray, d: np.ndarray, spread: np.ndarray, max_size: int = 4, lowest: float = 0.0
) -> list[tuple[int, ...]]:
    """The smallest sets of faulty rotors (0-based, sorted) that explain a wrench loss: d (4,
    N and N m, rows [T, L, M, N]) is within +-spread per channel of A (1 - k) for some k in
    [0, 1] that is 1 outside the set, A = B_f diag(f_c) (4 x m). [()] when d is within spread
    of 0 (no fault needed); [] when no set of up to max_size rotors explains it.

    This is the sparsity prior of docs/method.md §5.2 made explicit: few rotors fail at once, so
    the least number of faulty rotors that the data allow is the diagnosis, and two or more sets
    of that size are rotors the data cannot tell apart. Each set is one feasibility LP:
    min t subject to |A_S e_S - d| <= t spread, lowest <= e_S <= 1, and it explains d if
    t <= 1 (`lowest` below 0: the rotors may also give more than commanded)."""
    d, spread = np.asarray(d, float), np.maximum(np.asarray(spread, float), 1e-12)
    if np.all(np.abs(d) <= spread):
        return [()]
    m = a.shape[1]
    for size in range(1, min(max_size, m) + 1):
        found = []
        for subset in itertools.combinations(range(m), size):
            a_s = a[:, subset] / spread[:, None]
            scaled = d / spread
            # variables (e_S, t): A_S e_S - t <= d and -A_S e_S - t <= -d, per channel
            ones = np.ones((4, 1))
            lp = linprog(
                np.r_[np.zeros(size), 1.0],
                A_ub=np.block([[a_s, -ones], [-a_s, -ones]]),
                b_ub=np.r_[scaled, -scaled],
                bounds=[(lowest, 1.0)] * size + [(0.0, None)],
                method="highs",
            )
            if lp.status == 0 and lp.fun <= 1.0:
                found.append(subset)
        if found:
            return found
    return []


def faulty_rotors(bf: np.ndarray, d: np.ndarray, f: np.ndarray, z: float) -> list[list[int]]:
    """The sparsest sets of rotors (1-based; [[]]: none needed) that explain the mean of the
    fault vectors d (rows x 4) under the mean commands f (rows x m), to within z standard
    deviations of d's scatter over those rows: sparsest_explanations with
    A = B_f diag(mean f). A diverging estimate (d beyond what its mean and spread can hold in
    floating point, as in the rows before a simulation's "non-finite estimate" crash) explains
    nothing: []."""
    with np.errstate(over="ignore", invalid="ignore"):
        a, mean, spread = bf * f.mean(axis=0), d.mean(axis=0), z * d.std(axis=0)
    if not (np.isfinite(a).all() and np.isfinite(mean).all() and np.isfinite(spread).all()):
        return []
    sets = sparsest_explanations(a, mean, spread)
    return [[i + 1 for i in s] for s in sets]


def explain_events(
    events: list[dict[str, Any]],
    time: np.ndarray,
    d: np.ndarray,
    f: np.ndarray,
    bf: np.ndarray,
    rule: EventRule,
) -> None:
    """Adds to each event `explained_by`: the sparsest sets of rotors (1-based) that explain
    the mean fault vector d over the event's rows to within rule.z standard deviations of its
    spread there (sparsest_explanations, A = B_f diag(mean f)). More than one set: the data
    cannot tell those rotors apart, whatever the health fit chose (docs/method.md §5.2). For
    airframes with more rotors than the four channels of d; a four-rotor B_f is invertible and
    every loss has one explanation."""
    for e in events:
        end = time[-1] if e["end"] is None else e["end"]
        rows = (time >= e["onset"]) & (time <= end) & np.all(np.isfinite(d), axis=1)
        if not rows.any():
            continue
        e["explained_by"] = faulty_rotors(bf, d[rows], f[rows], rule.z)


def explained_by_outputs(
    events: list[dict[str, Any]],
    outputs: list[dict[str, Any]],
    time: np.ndarray,
    d: np.ndarray,
    f: np.ndarray,
    bf: np.ndarray,
    rule: EventRule,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(the events, those of them a departed output explains): a health event on a rotor whose
    output still follows the mixer, starting while other outputs have left it (from `rule.regain`
    s before their onset: the smoothed estimate moves ahead of a change), is explained by them
    when the mean fault vector over its rows is within rule.z standard deviations of a change
    of those rotors' thrust alone, a loss or a gain of up to their command (A = B_f diag(mean
    f) restricted to them, sparsest_explanations' LP).
    The output check saw those rotors go; the health fit spreads their loss over rotors whose
    columns of B_f it cannot tell apart from theirs (docs/method.md §9.12)."""
    kept, explained = [], []
    for e in events:
        # the outputs gone by the event's onset (allowing the smoother's lead); an event on a
        # rotor whose own output has gone by then is that output's
        gone = sorted(o["rotor"] for o in outputs if e["onset"] >= o["onset"] - rule.regain)
        end = time[-1] if e["end"] is None else e["end"]
        rows = (time >= e["onset"]) & (time <= end) & np.all(np.isfinite(d), axis=1)
        if not gone or e["rotor"] in gone or not rows.any():
            kept.append(e)
            continue
        cols = [r - 1 for r in gone]
        with np.errstate(over="ignore", invalid="ignore"):
            a = (bf * f[rows].mean(axis=0))[:, cols]
            mean, spread = d[rows].mean(axis=0), rule.z * d[rows].std(axis=0)
        found = np.isfinite(a).all() and np.isfinite(mean).all() and np.isfinite(spread).all()
        # a departed output may give more than the mixer asks as well as less (a hold above it)
        sets = sparsest_explanations(a, mean, spread, len(cols), -1.0) if found else []
        if sets not in ([], [()]):
            explained.append({**e, "explained_by_outputs": gone})
        else:
            kept.append(e)
    return kept, explained


def height_lost(events: list[dict[str, Any]], time: np.ndarray, x: np.ndarray) -> None:
    """Adds to each event (fault_events) the height the vehicle lost while it was active, from
    the measured states x (h, column 3; v_h, column 7): `height_lost` is the height at the
    onset less the least height from the onset to the end, and for a fault that ended
    "recovered", on until the vehicle stops sinking (v_h >= 0), as a fall outlives the fault
    that started it; with the least height, its time and the fastest sink rate. 0 when the
    vehicle never went below its onset height."""
    h, v = x[:, 3], x[:, 7]
    for e in events:
        i = int(np.searchsorted(time, e["onset"]))
        j = len(time) - 1 if e["end"] is None else int(np.searchsorted(time, e["end"]))
        if e["ended"] == "recovered":
            rising = np.flatnonzero(v[j:] >= 0.0)
            j = j + int(rising[0]) if rising.size else len(time) - 1
        span = slice(i, j + 1)
        low = i + int(np.nanargmin(h[span]))
        e["height_lost"] = max(float(h[i] - h[low]), 0.0)
        e["lowest"] = {"time": float(time[low]), "h": float(h[low])}
        e["sink_rate"] = max(-float(np.nanmin(v[span])), 0.0)


def capability_shortfall(
    time: np.ndarray,
    p: np.ndarray,
    radius: np.ndarray,
    error: np.ndarray,
    valid: np.ndarray,
    scale: np.ndarray | None = None,
) -> dict[str, Any] | None:
    """Where P (`p`, with the ball's radius epsilon rho_hat and the state error x_hat - x_ref
    of each row) is least on the `valid` rows and why, and how long it is 0 there by cause
    (docs/method.md §9.6): the margin (radius <= 0: no ball at all, whatever the state) or
    the state (outside a ball that is there). P clips at 0, so among the rows of the least P
    the one farthest from a ball is taken: no margin first, the least radius among those,
    then the largest distance over radius. Rows count for the clock's step each. None: no
    row is assessed. scale: P's per-state scales (§9.4; None: ones), the distance and its
    largest term are those of error ./ scale, the term's error in its state's unit."""
    rows = np.flatnonzero(valid & np.isfinite(p))
    if not len(rows):
        return None
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    scaled = error if scale is None else error / scale
    distance = np.linalg.norm(scaled[rows], axis=1)
    has_ball = radius[rows] > 0.0
    depth = np.where(has_ball, distance / np.where(has_ball, radius[rows], 1.0), np.inf)
    least = p[rows] == p[rows].min()
    order = np.lexsort((radius[rows], -depth, ~least))  # the last key sorts first
    at = int(rows[order[0]])
    zero = p[rows] <= 0.0
    largest = int(np.argmax(np.abs(scaled[at])))
    return {
        "time": float(time[at]),
        "cause": None if p[at] > 0.0 else "state" if has_ball[order[0]] else "margin",
        "state_error": float(distance[order[0]]),
        "radius": float(radius[at]),
        "largest": {"state": STATES[largest], "error": float(error[at, largest]),
                    "unit": STATE_UNITS[largest]},
        "zero_s": {"state": dt * int((zero & has_ball).sum()),
                   "margin": dt * int((zero & ~has_ball).sum())},
    }  # fmt: skip


# ---------------------------------------------------------------- whole-flight rotor health

WHOLE_FLIGHT = "whole-flight loss"  # the kind of event a persistent loss raises
CG_OFFSET = 0.05  # of the rotors' mean distance from the centre: a CG a vehicle may fly with
CG_SHIFT = 0.02  # of that distance: how far the CG may move between flights of one vehicle
HEALTH_BLOCK = 2.0  # s of steady flight per block of the whole-flight health
HEALTH_BLOCKS_AT_LEAST = 3  # blocks without which there is no interval
STEADY_TILT = 10.0  # deg, the most roll or pitch of a steady row
STEADY_CLIMB = 1.0  # m/s, the most |v_h| of a steady row
STEADY_THRUST = 0.95  # of f_max, the most any rotor is commanded on a steady row


def _upper_median(values: np.ndarray) -> np.ndarray:
    """The ceil(m/2)-th largest of each row (m columns): what a loss on fewer than half the
    rotors does not move (as in common_thrust_scale)."""
    m = values.shape[-1]
    return np.sort(values, axis=-1)[..., m - (m + 1) // 2]


def cg_allowance(bf: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per rotor: how far below and above 1 a healthy rotor's whole-flight health
    (rotor_health) reads when the centre of gravity sits `offset` of the rotors' mean distance
    from the centre in the worst direction, since the model puts the CG at the centre
    (docs/method.md §9.10). A CG at delta needs the moments W delta (the arm the weight W acts
    on), which the model reads as a loss of e = B_f^+ [0, W r sin a, W r cos a, 0] / f_h
    (f_h = B_f^+ [W, 0, 0, 0] the hover thrusts, r = offset times the mean rotor distance, a
    the direction): apparent health 1 - e, normalised by its upper median as rotor_health
    normalises, over 360 directions. W cancels. Quad X: 2 r / l for a CG on a rotor's arm,
    (1 - b) / (1 + b) - 1, b = sqrt(2) r / l, between two rotors."""
    pinv = np.linalg.pinv(bf)
    hover = pinv[:, 0]
    r = offset * float(np.mean(np.hypot(bf[1], bf[2])))
    a = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
    moments = r * np.vstack([np.sin(a), np.cos(a)])  # per unit weight
    apparent = 1.0 - (pinv[:, 1:3] @ moments) / hover[:, None]  # m x directions
    normalised = apparent / _upper_median(apparent.T)[None, :]
    return np.maximum(1.0 - normalised.min(axis=1), 0.0), np.maximum(
        normalised.max(axis=1) - 1.0, 0.0
    )


def steady_rows(
    time: np.ndarray,
    x: np.ndarray,
    f: np.ndarray,
    valid: np.ndarray,
    events: list[dict[str, Any]],
    rule: EventRule,
    f_max: np.ndarray,
    guard: float,
) -> np.ndarray:
    """The rows a whole-flight health is taken over: assessable, roll and pitch within
    STEADY_TILT deg, |v_h| within STEADY_CLIMB m/s, every rotor commanded between the health
    fit's guard and STEADY_THRUST of its f_max (a saturated or idle rotor says nothing of its
    health), and more than rule.evidence s from every fault event of any rotor (a fault moves
    the other rotors' commands too), except an event that lasts to the end of its assessable
    stretch from within rule.evidence s of that stretch's start: that is the flight's
    persistent state, which the whole-flight health is about."""
    tilt = np.radians(STEADY_TILT)
    steady = (
        valid
        & (np.abs(x[:, 0]) < tilt)
        & (np.abs(x[:, 1]) < tilt)
        & (np.abs(x[:, 7]) < STEADY_CLIMB)
        & np.all(f > guard * f_max, axis=1)
        & np.all(f < STEADY_THRUST * f_max, axis=1)
    )
    starts = [time[a] for a, _ in runs(valid)]
    for e in events:
        if e.get("kind") == WHOLE_FLIGHT:
            continue
        persistent = e["ended"] != "recovered" and any(
            0.0 <= e["onset"] - t <= rule.evidence for t in starts
        )
        if persistent:
            continue
        end = time[-1] if e["end"] is None else e["end"]
        steady &= ~((time >= e["onset"] - rule.evidence) & (time <= end + rule.evidence))
    return steady


def rotor_health(
    time: np.ndarray,
    d: np.ndarray,
    f: np.ndarray,
    bf: np.ndarray,
    steady: np.ndarray,
    z: float,
    offset: float = CG_OFFSET,
) -> list[dict[str, Any]]:
    """Each rotor's health over the flight's steady rows (docs/method.md §9.10): per row the
    unclipped health the fault vector d implies under the commands f, u = 1 - (B_f^+ d)_i /
    f_i (for four rotors the health fit's k before its clip at 1; more: the least-norm split),
    its median per block of HEALTH_BLOCK s of steady rows, each block normalised by its upper
    median over the rotors (a thrust curve or climb inflow moves every rotor alike, a damaged
    prop one), and the mean of the blocks. sigma is the blocks' standard deviation over the
    square root of their number; the interval is the health -+ z sigma widened by what a CG
    `offset` of the rotors' mean distance can make a healthy rotor read (cg_allowance): the
    true health may lie a low allowance above the estimate and a high allowance below it.
    low/high None: fewer than HEALTH_BLOCKS_AT_LEAST blocks."""
    m = f.shape[1]
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    rows = np.flatnonzero(steady & np.all(np.isfinite(d), axis=1) & np.all(f > 0.0, axis=1))
    allow_low, allow_high = cg_allowance(bf, offset)
    blocks = np.empty((0, m))
    if rows.size:
        u = 1.0 - (np.linalg.pinv(bf) @ d[rows].T).T / f[rows]
        # consecutive blocks of about HEALTH_BLOCK s of steady rows (their own time: the gaps
        # between steady stretches do not count)
        count = max(1, int(round(dt * rows.size / HEALTH_BLOCK)))
        parts = np.array_split(np.arange(rows.size), count)
        blocks = np.array([np.median(u[part], axis=0) for part in parts])
        blocks = blocks / _upper_median(blocks)[:, None]
    n = len(blocks)
    health = blocks.mean(axis=0) if n else np.full(m, np.nan)
    sigma = blocks.std(axis=0, ddof=1) / np.sqrt(n) if n >= HEALTH_BLOCKS_AT_LEAST else None
    out = []
    for i in range(m):
        entry: dict[str, Any] = {
            "rotor": i + 1,
            "health": float(health[i]) if n else None,
            "low": None,
            "high": None,
            "sigma": None if sigma is None else float(sigma[i]),
            "allowance": [float(allow_low[i]), float(allow_high[i])],
            "cg_offset": offset,
            "blocks": n,
            "steady_s": dt * int(rows.size),
        }
        if sigma is not None:
            entry["low"] = float(health[i] - z * sigma[i] - allow_high[i])
            entry["high"] = float(health[i] + z * sigma[i] + allow_low[i])
        out.append(entry)
    return out


def relative_health(
    health: list[dict[str, Any]],
    reference: list[dict[str, Any]],
    bf: np.ndarray,
    z: float,
    shift: float = CG_SHIFT,
) -> list[dict[str, Any]]:
    """rotor_health relative to a healthy flight of the same vehicle (its rotor_health): the
    ratio of the healths, which removes what the two flights share (the CG's place on the
    frame, trim), sigma the two in quadrature, and the interval widened only by what the CG
    moving by `shift` of the rotors' mean distance between the flights can do
    (cg_allowance)."""
    if len(reference) != len(health):
        raise ConfigError(
            f"reference: {len(reference)} rotors, the log has {len(health)}: not the same vehicle"
        )
    allow_low, allow_high = cg_allowance(bf, shift)
    out = []
    for i, (h, r) in enumerate(zip(health, reference, strict=True)):
        entry: dict[str, Any] = {
            **h,
            "absolute": {k: h[k] for k in ("health", "low", "high")},
            "reference": {k: r[k] for k in ("health", "sigma", "blocks")},
            "cg_offset": shift,
            "allowance": [float(allow_low[i]), float(allow_high[i])],
            "health": None,
            "sigma": None,
            "low": None,
            "high": None,
        }
        if h["health"] is not None and r["health"]:
            ratio = float(h["health"] / r["health"])
            entry["health"] = ratio
            if h["sigma"] is not None and r["sigma"] is not None:
                sigma = ratio * float(np.hypot(h["sigma"] / h["health"], r["sigma"] / r["health"]))
                entry["sigma"] = sigma
                entry["low"] = ratio - z * sigma - float(allow_high[i])
                entry["high"] = ratio + z * sigma + float(allow_low[i])
        out.append(entry)
    return out


def whole_flight_events(
    health: list[dict[str, Any]], time: np.ndarray, steady: np.ndarray
) -> list[dict[str, Any]]:
    """An event of kind WHOLE_FLIGHT for each rotor whose whole-flight health interval lies
    below 1 (rotor_health, relative_health): a loss beyond what the CG and the scatter of the
    flight's steady blocks explain. It spans the steady rows (onset, end: the first and last)."""
    rows = np.flatnonzero(steady)
    events = []
    for h in health:
        if h["high"] is None or h["high"] >= 1.0 or not rows.size:
            continue
        events.append(
            {
                "kind": WHOLE_FLIGHT,
                "rotor": h["rotor"],
                "onset": float(time[rows[0]]),
                "end": float(time[rows[-1]]),
                "ended": "whole flight",
                "health": h["health"],
                "health_low": max(0.0, h["low"]),
                "health_high": h["high"],
                "detected": None,
                "end_detected": None,
            }
        )
    return events
