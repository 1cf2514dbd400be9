"""The capability P in the replay's per-state scales (docs/method.md §5.4, §9.4): the scales
from the healthy recovery region (quadcap.specs.capability_scale), the core against its NumPy
port in those scales, a simulation still in the paper's raw-state norm, and a healthy climb and
turn (synthetic, known truth) and the labelled real logs keeping P >= 0.5."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import quadcap
from log_metrics import RFLYMAD, RFLYMAD_CASES
from quadcap import _core, flightlog, replay, specs
from quadcap.config import parse_config
from quadcap.formats import replay as fmt
from quadcap.scenario import build_spec as scenario_spec
from quadcap.scenario import plan, simulate
from quadcap.schema import packaged_config, read_yaml
from realistic_log import REAL_LOG
from reference_replay import replay_reference
from synthetic_log import LogPlan, write_log

HEALTHY_GOAL = 0.5  # P on healthy rows (issue 26, item 5) ...
HEALTHY_SHARE = 0.99  # ... on at least this share of them, and never 0


def px4_data(duration: float, faults: list | None = None) -> dict:
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = faults or []
    data["sim"]["duration"] = duration
    return data


def flight_of(data: dict, seed: int = 3):
    config = parse_config(data)
    run = simulate(config, seed=seed)
    folder = Path(tempfile.mkdtemp(prefix="quadcap-capability-"))
    ulg, _ = write_log(run, LogPlan(seed=seed), folder)
    flight = flightlog.align(flightlog.read_ulog(ulg), config.log, config.airframe.f_max)
    return config, run, ulg, flight


@pytest.fixture(scope="module")
def px4_plan():
    return plan(parse_config(px4_data(1.0)))


def test_scales_come_from_the_recovery_region(px4_plan):
    """Heading and height are left out; every other scale is >= 1 (the healthy ball lies in
    the region, so each axis reaches at least rho_T: the replay's P is never below the
    paper's); with the height free the climb rate is a single integrator whose weaker side is
    gravity's (the rotors can only cut thrust), so its reach is g T."""
    p = px4_plan
    s = specs.capability_scale(p)
    a, af = p.config.assessment, p.config.airframe
    assert np.isinf(s[[2, 3]]).all()
    assert np.all(s[[0, 1, 4, 5, 6, 7]] >= 1.0)
    rho = p.margin.margin(np.ones(af.rotor_count))
    reach = specs.recovery_reach(af, a.horizon, a.steps)
    assert reach[7] == pytest.approx(af.gravity * a.horizon, rel=1e-6)
    np.testing.assert_allclose(s * rho, reach, rtol=1e-12)


def test_acai_measure_keeps_the_raw_norm():
    data = px4_data(1.0)
    data["assessment"] = {"measure": "acai", "epsilon": 0.4}
    assert np.array_equal(specs.capability_scale(plan(parse_config(data))), np.ones(8))


def test_a_simulation_keeps_the_paper_norm(px4_plan):
    """`quadcap simulate` measures P in the raw-state norm (ones); the replay's spec carries
    capability_scale."""
    assert np.array_equal(scenario_spec(px4_plan).assessment.state_scale, np.ones(8))
    replayed = replay.build_spec(px4_plan, 0.02).assessment.state_scale
    np.testing.assert_array_equal(replayed, specs.capability_scale(px4_plan))


def test_bad_scales_are_refused(px4_plan):
    settings = specs.assessment_settings(px4_plan, 0.02, np.array([1, 1, 1, 0, 1, 1, 1, 1.0]))
    with pytest.raises(ValueError, match="state_scale"):
        settings.validate(4)
    settings.state_scale = np.array([1, 1, np.nan, 1, 1, 1, 1, 1.0])
    with pytest.raises(ValueError, match="state_scale"):
        settings.validate(4)


def test_core_matches_port_in_given_scales():
    """run_replay's P and x_error agree with the NumPy port to 1e-9 in arbitrary per-state
    scales, one of them +inf (a state left out), causal and smoothed."""
    data = px4_data(1.5, [{"rotor": 1, "step": {"at": 0.5, "to": 0.6}}])
    data["assessment"] = {
        "measure": "acai",
        "rho_fit": {"family": "quadratic", "coefficients": [0.0, 2.0, -1.0]},
        "epsilon": 0.4,
    }
    config, _, _, flight = flight_of(data, seed=1)
    af = config.airframe

    def acai(k):
        return quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point)

    scale = np.array([0.5, 0.7, np.inf, 3.0, 2.0, 2.5, 0.4, 1.5])
    p = plan(config)
    spec = replay.build_spec(p, flight.dt)
    spec.assessment.state_scale = scale
    result = _core.run_replay(spec, flight.x, flight.f)
    ref = replay_reference(p, flight.x, flight.f, flight.dt, acai, smooth=True, scale=scale)
    assert 0.0 < np.mean(ref["P"] > 0) < 1.0  # the scales matter on these rows
    fields = {"P": "capability", "x_error": "x_error"}
    for key, field in fields.items():
        np.testing.assert_allclose(getattr(result, field), ref[key], rtol=0, atol=1e-9)
        smoothed = getattr(result, f"{field}_smooth")
        np.testing.assert_allclose(smoothed, ref[f"{key}_smooth"], rtol=0, atol=1e-9)


def test_healthy_climb_and_turn_keep_capability():
    """A healthy px4-quadx climbing 4 m (at up to 3.7 m/s) and turning 0.3 rad at once, its
    yaw rate peaking near PX4's automatic limit (MPC_YAWRAUTO_MAX, 45 deg/s); the PD's own
    set-points, which the synthetic log does not hold, so P is against level flight along the
    vertical path and heading. In the raw-state norm the turn's yaw rate empties the ball; in
    the replay's scales P stays >= 0.5 on every row, causal and smoothed."""
    data = px4_data(8.0)
    data["controller"]["reference"] = {"h": 14.0, "psi": 0.3}
    config, _, ulg, flight = flight_of(data)
    assert np.ptp(flight.x[:, 3]) > 3.0 and np.ptp(flight.x[:, 2]) > 0.25  # climbed, turned
    assert 0.6 < np.abs(flight.x[:, 6]).max() < 1.0  # rad/s
    out = replay.replay(ulg, config)
    for key in (fmt.P, fmt.SMOOTHED_P):
        p_row = out.arrays[key][np.isfinite(out.arrays[key])]
        assert len(p_row) > 0.9 * len(out.time)
        assert p_row.min() >= HEALTHY_GOAL, key
    spec = replay.build_spec(out.plan, flight.dt)
    spec.assessment.state_scale = np.ones(8)  # the paper's norm on the same rows
    raw = _core.run_replay(spec, flight.x, out.arrays[fmt.COMMAND_F], flight.reference)
    assert raw.capability.min() < HEALTHY_GOAL


def _healthy_figures(run, fault_time: float | None) -> tuple[int, float, float]:
    """(rows, share of P = 0, share of P >= 0.5) of the summary's P on the assessed rows before
    fault_time and outside every event found (the ground-effect band is never assessed)."""
    key = fmt.SMOOTHED_P if run.summary["estimate"] == "smoothed" else fmt.P
    p, t = run.arrays[key], run.time
    ok = np.isfinite(p) & (t < (np.inf if fault_time is None else fault_time))
    for e in run.summary["events"]:
        ok &= ~((t >= e["onset"]) & (t <= (np.inf if e["end"] is None else e["end"])))
    return int(ok.sum()), float(np.mean(p[ok] == 0)), float(np.mean(p[ok] >= HEALTHY_GOAL))


@pytest.mark.shared_data("rflymad-hil-motor-failure", "px4-quadx-rotor-faults")
def test_healthy_rows_of_the_labelled_logs_keep_capability():
    """The seven RflyMAD logs (healthy before motor 1's PWM jump) and the shared PX4 log
    (outside its events): no healthy row has P = 0, and P >= 0.5 on 99 % of them."""
    rflymad = plan(parse_config(read_yaml(packaged_config("rflymad-hil"))))
    cases = [(RFLYMAD / name, rflymad, jump) for name, _, jump in RFLYMAD_CASES]
    cases.append((REAL_LOG, plan(parse_config(read_yaml(packaged_config("px4-quadx")))), None))
    for path, p, jump in cases:
        rows, zero, kept = _healthy_figures(replay.replay(path, p), jump)
        assert rows > 1000, path.name
        assert zero == 0.0 and kept >= HEALTHY_SHARE, (path.name, zero, kept)
