"""quadcap.diagnosis on constructed flights whose truth is known by construction: where the
hover model stops holding, the first hover's thrust scale, the common thrust scale, and the
CUSUM event rule (onset, end, level, how an event ended)."""

from __future__ import annotations

import numpy as np
import pytest
import reference_replay
from quadcap import diagnosis
from quadcap.config import EventRule

MASS, G, M = 1.4, 9.8, 4
RULE = EventRule()


def hover_flight(duration: float = 20.0, rate: float = 50.0):
    """A level hover at 10 m: the four rotors carry the weight exactly."""
    time = np.arange(0.0, duration, 1 / rate)
    x = np.zeros((len(time), 8))
    x[:, 3] = 10.0
    f = np.full((len(time), M), MASS * G / M)
    return time, x, f


def test_a_level_hover_is_inside_the_hover_model():
    time, x, f = hover_flight()
    assert diagnosis.outside_hover_model(time, x, f, MASS, G, RULE) == []


def test_tumble_free_fall_and_ground_are_found_with_their_reasons():
    time, x, f = hover_flight(30.0)
    roll = (time >= 5) & (time < 6)
    x[roll, 0] = np.radians(75.0)  # rolled past the 60 deg limit, holding height
    f[roll] /= np.cos(np.radians(75.0))
    fall = (time >= 12) & (time < 13)
    x[fall, 7] = -G * (time[fall] - 12)  # no force at all for a second: free fall
    x[(time >= 13) & (time < 25), 7] = x[fall, 7][-1]  # then a steady descent
    x[:, 3] = 10.0 + np.cumsum(x[::-1, 7])[::-1] / -50.0  # down to 10 m at 25 s
    f[time >= 25] = 0.1 * MASS * G / M  # motors idle, the vehicle does not fall: on the ground
    stretches = diagnosis.outside_hover_model(time, x, f, MASS, G, RULE)
    reasons = [(s.reason, time[s.start]) for s in stretches]
    assert reasons[0][0] == diagnosis.ATTITUDE and reasons[0][1] == pytest.approx(5.0)
    assert reasons[1][0] == diagnosis.FREE_FALL
    assert 11.7 <= reasons[1][1] <= 12.3  # the 0.5 s averaging window blurs the edge
    # the last metre of the descent takes 0.1 s: near the ground, then on it
    assert reasons[-1][0] in diagnosis.ON_GROUND
    assert 24.7 <= reasons[-1][1] <= 25.01
    assert 24.7 <= time[stretches[-1].contact] <= 25.01
    mask = diagnosis.assessable(len(time), stretches)
    assert mask[(time > 8) & (time < 10)].all() and not mask[time > 26].any()


def test_ground_effect_band_on_take_off_and_landing():
    """On the ground at 0 m to 5 s, a climb at 0.5 m/s to 10 m, a hover, a descent at 0.5 m/s
    and on the ground again from 50 s: the rows below 1 m (RULE.ground_effect) of the ground
    level are near the ground, the touch-down is where the ground takes the weight."""
    time = np.arange(0.0, 60.0, 0.02)
    h = np.clip(np.minimum(0.5 * (time - 5.0), 0.5 * (50.0 - time)), 0.0, 10.0)
    x = np.zeros((len(time), 8))
    x[:, 3], x[:, 7] = h, np.gradient(h, time)
    f = np.full((len(time), M), MASS * G / M)
    idle = (time < 5.0) | (time >= 50.0)
    f[idle] = 0.1 * MASS * G / M
    stretches = diagnosis.outside_hover_model(time, x, f, MASS, G, RULE)
    first, last = stretches[0], stretches[-1]
    assert first.start == 0 and time[first.stop] == pytest.approx(7.0, abs=0.05)  # h = 1 m
    assert last.reason == diagnosis.NEAR_GROUND
    assert time[last.start] == pytest.approx(48.0, abs=0.05)  # h = 1 m on the way down
    assert 49.7 <= time[last.contact] <= 50.01
    # a log that never sits on the ground has no ground level, so no band
    air = ~idle & (h > 0.5)
    assert diagnosis.outside_hover_model(time[air], x[air], f[air], MASS, G, RULE) == []
    # the logged height drifts 4 m down over the flight (a barometer): each contact has its
    # own level, so the take-off's band ends 1 m above the pad's median height, and the
    # landing's starts 1 m above the drifted ground's (one level for both misplaced either)
    drifted = x.copy()
    drifted[:, 3] = h - 4.0 * time / 60.0
    drifted[:, 7] = np.gradient(drifted[:, 3], time)
    stretches = diagnosis.outside_hover_model(time, drifted, f, MASS, G, RULE)
    first, last = stretches[0], stretches[-1]
    pad, ground = np.median(drifted[time < 5.0, 3]), np.median(drifted[time >= 50.0, 3])
    climb = np.flatnonzero((time > 5.0) & (drifted[:, 3] >= pad + RULE.ground_effect))[0]
    descent = np.flatnonzero((time < 50.0) & (drifted[:, 3] >= ground + RULE.ground_effect))[-1]
    # (the ground stretches' edges, hence their medians, move by the force test's window)
    assert first.start == 0 and abs(first.stop - climb) <= 2
    assert last.reason == diagnosis.NEAR_GROUND and abs(last.start - (descent + 1)) <= 2


def test_short_returns_inside_the_limits_do_not_end_a_loss_of_control():
    time, x, f = hover_flight(20.0)
    for roll in ((time >= 5) & (time < 6), (time >= 6.5) & (time < 7)):  # back for 0.5 s
        x[roll, 0] = np.radians(70.0)  # (< regain, 2 s), holding height
        f[roll] /= np.cos(np.radians(70.0))
    (stretch,) = diagnosis.outside_hover_model(time, x, f, MASS, G, RULE)
    assert time[stretch.start] == pytest.approx(5.0) and time[stretch.stop - 1] < 7.0


def test_thrust_scale_of_the_first_hover():
    time, x, f = hover_flight(30.0)
    f *= 1 / 0.9  # the curve promises 11 % more thrust than the rotors give
    f[time > 15] *= 1.3  # a later fault: the autopilot asks for more (not the calibration's)
    x[time < 2, 3] = 5.0 * time[time < 2]  # take-off from 0 m (a climb at 5 m/s, no hover)
    x[time < 2, 7] = 5.0
    valid = np.ones(len(time), dtype=bool)
    found = diagnosis.hover_thrust_scale(time, x, f, MASS, G, valid, RULE)
    assert found["scale"] == pytest.approx(0.9, rel=1e-9)
    assert found["window"][1] - found["window"][0] == pytest.approx(RULE.calibration, abs=0.05)
    valid[:] = False  # nothing inside the hover model: no hover to calibrate on
    assert diagnosis.hover_thrust_scale(time, x, f, MASS, G, valid, RULE)["scale"] == 1.0


def test_common_scale_follows_a_shared_drop_and_ignores_one_rotor():
    n = 1000
    k = np.ones((n, M))
    k[200:600] *= 0.85  # all rotors together: model error
    k[400:800, 1] = 0.3  # one rotor's fault on top
    valid = np.ones(n, dtype=bool)
    c = diagnosis.common_thrust_scale(k, valid, 25)
    assert np.allclose(c[230:600], 0.85) and np.allclose(c[630:], 1.0)
    assert np.allclose(c[:200], 1.0)  # trailing: nothing before the drop


def _events(k, k_std=None, valid=None, stretches=(), rate=100.0, centred=False):
    time = np.arange(len(k)) / rate
    k_std = np.full_like(k, 0.02) if k_std is None else k_std
    valid = np.ones(len(k), dtype=bool) if valid is None else valid
    return time, diagnosis.fault_events(time, k, k_std, valid, list(stretches), RULE, centred)


def test_a_smoothed_step_is_timed_at_its_centre():
    """A loss of 0.6 from 10 s to 20 s as a smoother spreads it (a linear ramp 0.2 s either
    side of each edge): the CUSUM change point, where the loss passes min_loss / 2 (0.15, a
    quarter of the way down the ramp), leads the onset by 0.1 s; the centred rule times the
    edges themselves."""
    n = 3000
    time = np.arange(n) / 100.0
    edge = np.clip((time - 9.8) / 0.4, 0, 1) * np.clip((20.2 - time) / 0.4, 0, 1)
    k = np.ones((n, M))
    k[:, 0] = 1 - 0.6 * edge
    (lead,) = _events(k)[1]
    assert lead["onset"] == pytest.approx(9.9, abs=0.011)
    (event,) = _events(k, centred=True)[1]
    assert event["onset"] == pytest.approx(10.0, abs=0.011)
    assert event["end"] == pytest.approx(20.0, abs=0.011)
    assert event["health"] == pytest.approx(0.4)


def test_cusum_events_onset_end_level_against_the_construction():
    rng = np.random.default_rng(3)
    n = 4000  # 40 s at 100 Hz
    k = np.clip(1 + 0.03 * rng.standard_normal((n, M)), 0, 1)
    k[1000:2000, 0] = 0.4 + 0.03 * rng.standard_normal(1000)  # 10-20 s, level 0.4
    k[3000:, 2] = 0.0  # from 30 s to the end: total loss
    time, events = _events(k)
    assert [(e["rotor"], e["ended"]) for e in events] == [(1, "recovered"), (3, "log ended")]
    first, second = events
    assert first["onset"] == pytest.approx(10.0, abs=0.05)
    assert first["end"] == pytest.approx(20.0, abs=0.05)
    # raised once evidence (1 s) of (loss - min_loss / 2) / sigma has built up: about
    # 1 s x 0.04 / 0.45 after the onset, sigma = sqrt(0.02^2 + s^2) with s the scatter
    assert first["onset"] < first["detected"] < first["onset"] + 0.2
    assert first["end"] < first["end_detected"] < first["end"] + 0.3
    assert first["health"] == pytest.approx(0.4, abs=0.02)
    assert first["health_low"] < 0.4 < first["health_high"]
    assert second["onset"] == pytest.approx(30.0, abs=0.02) and second["end"] is None


@pytest.mark.parametrize("window", [1, 7, diagnosis.CUSUM_WINDOW])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cusum_in_windows_matches_the_row_by_row_recursion(monkeypatch, window, seed):
    """The vector form (windows carried into each other, ended at each crossing) against the
    plain recursion of tests/reference_replay.py on a noisy rotor with many events of random
    length and level, uneven time steps, infinite sigma rows and breaks in the data."""
    monkeypatch.setattr(diagnosis, "CUSUM_WINDOW", window)
    rng = np.random.default_rng(seed)
    n = 6000
    time = np.cumsum(rng.uniform(0.002, 0.006, n))
    loss = 0.05 * rng.standard_normal(n)
    for a in rng.integers(0, n, 25):
        loss[a : a + rng.integers(20, 600)] += rng.uniform(0.1, 1.0)
    sigma = rng.uniform(0.02, 0.1, n)
    sigma[rng.integers(0, n, 50)] = np.inf
    ok = rng.random(n) > 0.002
    ok[4000:4100] = False
    want = reference_replay.cusum_events(time, loss, sigma, ok, RULE)
    got = diagnosis._cusum_events(time, loss, sigma, ok, RULE)
    assert len(want) > 10
    assert got == want


def test_noise_dips_and_losses_below_min_loss_make_no_event():
    n = 3000
    k = np.ones((n, M))
    k[500:2500, 0] = 1 - 0.5 * RULE.min_loss  # a loss at the CUSUM's reference: no drift
    k[2700:2710, 1] = 0.7  # 0.1 s dip of 0.3: (0.3 - 0.15) / 0.02 * 0.1 s < 1 s of evidence
    assert _events(k)[1] == []


def test_an_event_active_at_a_loss_of_control_ends_there():
    n = 2000
    k = np.ones((n, M))
    k[1000:, 0] = 0.0  # the fault at 10 s
    valid = np.ones(n, dtype=bool)
    valid[1030:] = False  # control lost 0.3 s later
    stretch = diagnosis.Stretch(1030, n, diagnosis.ATTITUDE)
    time, (event,) = _events(k, valid=valid, stretches=[stretch])
    assert event["rotor"] == 1 and event["ended"] == "control lost"
    assert event["onset"] == pytest.approx(10.0, abs=0.011)
    assert event["end"] == pytest.approx(time[1030])
    assert event["health"] == pytest.approx(0.0)


def test_detection_time_of_a_total_loss_is_the_evidence_over_its_drift():
    """The CUSUM alarms when (loss - min_loss/2) / sigma summed over time passes `evidence`:
    for a total loss with sigma = s (the healthy scatter, here from the noise), after
    evidence * s / (1 - min_loss / 2) seconds."""
    n = 2000
    rng = np.random.default_rng(0)
    k = np.clip(1 + 0.05 * rng.standard_normal((n, M)), 0, 1)
    k[1000:, 0] = 0.0
    valid = np.ones(n, dtype=bool)
    valid[1000 + 30 :] = False  # 0.3 s of data after the fault
    stretch = diagnosis.Stretch(1030, n, diagnosis.ATTITUDE)
    _, events = _events(k, k_std=np.zeros_like(k), valid=valid, stretches=[stretch])
    s = diagnosis.healthy_scatter(k, valid)
    assert s == pytest.approx(0.05, rel=0.15)
    assert RULE.evidence * s / (1 - RULE.min_loss / 2) < 0.3  # within the 0.3 s of data
    assert [e["rotor"] for e in events] == [1]


def test_measurement_noise_matches_the_innovations_covariance():
    """Innovations drawn with variance P_prior + R_true, and a filter that expected
    P_prior + r: covariance matching recovers R_true, whatever r was."""
    rng = np.random.default_rng(5)
    n = 20000
    prior = np.tile([1e-4, 4e-4], (n, 1)) * (1 + rng.uniform(0, 1, (n, 2)))
    r_true, r = np.array([2e-4, 1e-3]), np.array([1e-2, 1e-5])
    nu = rng.standard_normal((n, 2)) * np.sqrt(prior + r_true)
    valid = np.ones(n, dtype=bool)
    found = diagnosis.measurement_noise(nu, prior + r, r, valid)
    assert found == pytest.approx(r_true, rel=0.05)


def test_a_commanded_thrust_cut_is_not_free_fall():
    """An autopilot braking a climb: thrust cut to a fifth of the weight for a second, so the
    vehicle decelerates at 0.8 g as commanded; the same deceleration with the thrust still at
    the weight (a motor failure) is free fall."""
    time, x, f = hover_flight(20.0)
    cut = (time >= 8) & (time < 9)
    x[:, 7] = 5.0 - 0.8 * G * np.clip(time - 8, 0, 1)  # climbing at 5 m/s, then braking
    x[:, 3] = 10 + np.cumsum(x[:, 7]) / 50.0
    braking = f.copy()
    braking[cut] *= 0.2
    assert diagnosis.outside_hover_model(time, x, braking, MASS, G, RULE) == []
    (stretch,) = diagnosis.outside_hover_model(time, x, f, MASS, G, RULE)
    assert stretch.reason == diagnosis.FREE_FALL
    assert 7.7 <= time[stretch.start] <= 8.3


def test_change_walk_frees_a_rotor_only_at_its_change_points():
    """The second smoothed pass's walk: 1 for rotor 1 within evidence / 2 of its onset and end,
    a second's walk at once for all rotors at the stretch's first row, the floor for a healthy
    rotor elsewhere; inside the event it follows the command's range times the loss."""
    n, rate = 3000, 100.0
    time = np.arange(n) / rate
    valid = np.ones(n, dtype=bool)
    f = np.full((n, M), 3.0)
    f[1500:1600, 0] += np.linspace(0.0, 2.0, 100)  # the command of the faulty rotor moves by 2 N
    f[1600:2000, 0] = 5.0
    k = np.ones((n, M))
    k[1000:2000, 0] = 0.5
    event = {"rotor": 1, "onset": 10.0, "end": 20.0}
    rotor_walk = 0.04  # N^2 per row
    walk = diagnosis.change_walk(time, [event], valid, RULE, f, k, rotor_walk)
    half = RULE.evidence / 2
    near = (np.abs(time - 10.0) <= half) | (np.abs(time - 20.0) <= half)
    rows = int(RULE.evidence * rate)
    assert np.all(walk[near, 0] == 1.0) and np.all(walk[0] == rows)
    assert np.all(walk[1:, 1:] == diagnosis.SEGMENT_WALK)
    quiet = (time > 11) & (time < 14)
    assert np.all(walk[quiet, 0] == diagnosis.SEGMENT_WALK)  # a steady command: the floor
    # the window of row 1550 holds the whole 2 N ramp: (loss 0.5 x 2 N)^2 over the walk's variance
    assert walk[1550, 0] == pytest.approx((0.5 * 2.0) ** 2 / (rotor_walk * rows))


def test_capability_shortfall_names_the_cause_and_times_it():
    """P = 0 counted by cause on a constructed clock (50 Hz, 10 s): a 7.8 Hz roll-rate swing
    of 0.8 rad/s leaves a ball of radius 0.5 for part of each period in the first 4 s (the
    state), rho_hat <= 0 for 1 s (the margin, whatever the state), and an unassessed second
    that does not count. P is 0 on both, and the least P is placed where there is no ball,
    at its least radius; without the margin's second, at the largest distance over radius."""
    time = np.arange(0.0, 10.0, 0.02)
    error = np.zeros((len(time), 8))
    swing = time < 4.0
    error[swing, 4] = 0.8 * np.sin(2 * np.pi * 7.8 * time[swing])
    error[:, 0] = 0.05
    radius = np.full(len(time), 0.5)
    no_ball = (time >= 6.0) & (time < 7.0)
    radius[no_ball] = -0.02 - 0.01 * np.sin(np.pi * (time[no_ball] - 6.0))  # least at 6.5 s
    valid = ~((time >= 8.0) & (time < 9.0))
    radius[~valid] = -1.0  # the least of all, were it assessed
    distance = np.linalg.norm(error, axis=1)
    p = np.where(radius > 0, np.maximum(1 - distance / np.where(radius > 0, radius, 1), 0), 0)
    short = diagnosis.capability_shortfall(time, p, radius, error, valid)
    outside = swing & (distance >= 0.5)
    assert 0.5 < outside.mean() * 10 < 4.0  # the swing leaves the ball part of the time
    assert short["cause"] == "margin" and short["time"] == pytest.approx(6.5)
    assert short["radius"] == pytest.approx(-0.03)
    assert short["zero_s"]["state"] == pytest.approx(0.02 * outside.sum())
    assert short["zero_s"]["margin"] == pytest.approx(1.0)

    radius[no_ball] = 0.5  # the state alone: the row farthest outside its ball
    p = np.where(radius > 0, np.maximum(1 - distance / np.where(radius > 0, radius, 1), 0), 0)
    short = diagnosis.capability_shortfall(time, p, radius, error, valid)
    worst = int(np.argmax(np.where(valid, distance, 0)))
    assert short["cause"] == "state" and short["time"] == pytest.approx(time[worst])
    assert short["largest"] == {"state": "p", "error": error[worst, 4], "unit": "rad/s"}
    assert short["state_error"] == pytest.approx(distance[worst])
    assert short["zero_s"]["margin"] == 0.0

    calm = np.where(swing, 0.0, 0.01)  # P > 0 everywhere: the least P, and no cause
    error[:, 4] = calm
    p = 1 - np.linalg.norm(error, axis=1) / radius
    short = diagnosis.capability_shortfall(time, p, radius, error, valid)
    assert short["cause"] is None and short["time"] >= 4.0
    assert short["zero_s"] == {"state": 0.0, "margin": 0.0}
    assert diagnosis.capability_shortfall(time, p, radius, error, valid & False) is None


def test_height_lost_follows_a_fall_past_the_end_of_its_fault():
    """A hover at 50 m, a fault from 10 to 12 s that drops the vehicle at 5 m/s until 18 s (it
    is still sinking when the fault has ended: the fall outlives it) and then climbs: the
    event loses 40 m, down to 10 m at 18 s. The same event ended by a loss of control counts
    only to its end (2 s of the fall, 10 m)."""
    time = np.arange(0.0, 30.0, 0.02)
    v = np.where((time >= 10.0) & (time < 18.0), -5.0, 0.0)
    v[time >= 18.0] = 1.0
    x = np.zeros((len(time), 8))
    x[:, 7] = v
    x[:, 3] = 50.0 + np.concatenate([[0.0], np.cumsum(v[:-1] * 0.02)])
    event = {"rotor": 1, "onset": 10.0, "end": 12.0, "ended": "recovered"}
    lost = {**event, "ended": "control lost"}
    calm = {**event, "onset": 20.0, "end": 25.0}  # climbing: nothing lost
    diagnosis.height_lost([event, lost, calm], time, x)
    assert event["height_lost"] == pytest.approx(40.0, abs=0.11)
    assert event["lowest"]["time"] == pytest.approx(18.0, abs=0.03)
    assert event["sink_rate"] == 5.0
    assert lost["height_lost"] == pytest.approx(10.0, abs=0.11)
    assert calm["height_lost"] == 0.0 and calm["sink_rate"] == 0.0


def test_a_spin_beyond_the_yaw_rate_limit_is_a_loss_of_control():
    """A yaw rate past rule.yaw_rate_limit (200 deg/s) for 2 s is a spinning stretch; 190
    deg/s, a fast but commanded turn, is not, nor a two-sample spike of 1100 deg/s."""
    time, x, f = hover_flight(20.0)
    x[(time >= 4) & (time < 6), 6] = np.radians(190.0)
    spin = (time >= 10) & (time < 12)
    x[spin, 6] = np.radians(210.0)
    x[[700, 701], 6] = np.radians(-1100.0)  # a gyro's spike at 14 s, as at a touch-down
    stretches = diagnosis.outside_hover_model(time, x, f, MASS, G, RULE)
    assert [s.reason for s in stretches] == [diagnosis.SPINNING]
    # the 0.5 s average blurs the edges by at most its half-width
    edges = time[stretches[0].start], time[stretches[0].stop - 1]
    assert abs(edges[0] - 10.0) <= RULE.window / 2 and abs(edges[1] - 12.0) <= RULE.window / 2


def test_a_health_event_is_explained_by_a_departed_output_only_when_its_loss_fits():
    """Rotor 1's output left the mixer at 5 s. The fault vector of a loss of rotor 1 alone
    explains an event the health fit put on rotor 2; a loss of rotors 1 and 2 together does
    not, nor does an event on rotor 2 long before rotor 1's output went."""
    bf = np.array(
        [
            [1.0] * 4,
            [-0.16, 0.16, 0.16, -0.16],
            [0.16, -0.16, 0.16, -0.16],
            [0.02, 0.02, -0.02, -0.02],
        ]
    )
    time = np.arange(0.0, 10.0, 0.02)
    f = np.full((len(time), 4), MASS * G / 4)
    rng = np.random.default_rng(4)
    outputs = [{"rotor": 1, "onset": 5.0}]
    event = {"rotor": 2, "onset": 5.1, "end": None}

    def split(loss: np.ndarray) -> tuple[list, list]:
        d = np.where(time[:, None] >= 5.0, bf @ (loss * f[0]), 0.0)
        d = d + 0.01 * rng.standard_normal(d.shape)
        return diagnosis.explained_by_outputs([event], outputs, time, d, f, bf, RULE)

    kept, explained = split(np.array([0.8, 0.0, 0.0, 0.0]))
    assert kept == [] and explained[0]["explained_by_outputs"] == [1]
    kept, explained = split(np.array([0.8, 0.6, 0.0, 0.0]))
    assert kept == [event] and explained == []
    early = {**event, "onset": 1.0}
    assert diagnosis.explained_by_outputs(
        [early], outputs, time, np.zeros((len(time), 4)), f, bf, RULE
    ) == ([early], [])
