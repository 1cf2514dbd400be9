"""Whole-flight rotor health (docs/method.md §9.10; quadcap.diagnosis.rotor_health): a damaged
propeller's persistent loss found with the true level inside its interval on synthetic logs of
known truth, a healthy vehicle with its CG off the middle raising no event, a healthy flight as
the reference, and the labelled real logs' healthy rotors near 1."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import log_metrics as lm
import numpy as np
import pytest
import realistic_log as rl
from click.testing import CliRunner
from quadcap import diagnosis, load_config, replay
from quadcap.cli import main
from quadcap.scenario import plan
from quadcap.schema import packaged_config

needs_real = pytest.mark.shared_data("px4-quadx-rotor-faults")
needs_rflymad = pytest.mark.shared_data("rflymad-hil-motor-failure")

WHOLE = {  # case name -> (rotor, true health): a damaged prop from the start of the flight
    "whole-0.85-r1": (1, 0.85),
    "whole-0.75-r3": (3, 0.75),
}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, rl.SyntheticLog]:
    folder = tmp_path_factory.mktemp("whole")
    cases = [
        rl.Case("whole-0.85-r1", [rl._step(1, 0.0, 0.85, None)], 20.0, seed=31, log_seed=41),
        rl.Case("whole-0.75-r3", [rl._step(3, 0.0, 0.75, None)], 20.0, seed=32, log_seed=42),
        rl.Case("hover", [], 20.0, seed=11, log_seed=21),
        rl.Case("hover-2", [], 20.0, seed=33, log_seed=43),
    ]
    return {case.name: rl.write_case(case, folder) for case in cases}


def _whole_flight(summary: dict) -> list[int]:
    return [e["rotor"] for e in summary["events"] if e.get("kind") == diagnosis.WHOLE_FLIGHT]


def test_cg_allowance_of_a_quad_x_is_the_moment_balance():
    """A CG r off the middle on a rotor's arm: that rotor carries 2 r / l more; between two
    rotors each of the nearer two sqrt(2) r / l more and the far two as much less, which the
    upper median's normalisation doubles to (1 - b) / (1 + b)."""
    bf = rl.px4_quadx().airframe.B_f
    low, high = diagnosis.cg_allowance(bf, 0.05)
    b = np.sqrt(2.0) * 0.05
    np.testing.assert_allclose(low, 1.0 - (1.0 - b) / (1.0 + b), atol=1e-3)  # the worst: near it
    np.testing.assert_allclose(high, 2.0 * 0.05, atol=1e-4)


@pytest.mark.parametrize("name", sorted(WHOLE))
def test_a_damaged_prop_is_found_with_its_level_inside_the_interval(logs, name):
    log = logs[name]
    rotor, truth = WHOLE[name]
    summary = replay.replay(log.ulg, log.config).summary
    health = summary["rotor_health"]
    h = health[rotor - 1]
    print(name, [(e["rotor"], round(e["health"], 3), e["low"], e["high"]) for e in health])
    assert h["low"] <= truth <= h["high"]
    assert abs(h["health"] - truth) < 0.02
    for other in health:
        if other["rotor"] != rotor:
            assert other["low"] <= 1.0 <= other["high"]
    # the loss lies beyond what a CG 5 % of the arm off the middle and the scatter explain
    assert _whole_flight(summary) == [rotor]


def _cg_offset_flight(log: rl.SyntheticLog, offset: float, angle: float):
    """The healthy log's flight as if its CG sat `offset` of the arm off the middle towards
    `angle` (rad from body x): each rotor's command times 1 + e_i, e = B_f^+ [0, W r sin a,
    W r cos a, 0] / f_h, so that the commands' moment about the centre balances the weight's
    about the CG (what the autopilot commands to hold attitude); the vehicle flies the same."""
    p = plan(log.config)
    flight = replay.flightlog.read_flight_log(log.ulg, p.config.log, p.config.airframe.f_max)
    bf = p.config.airframe.B_f
    pinv = np.linalg.pinv(bf)
    r = offset * float(np.mean(np.hypot(bf[1], bf[2])))
    e = pinv[:, 1:3] @ (r * np.array([np.sin(angle), np.cos(angle)])) / pinv[:, 0]
    return p, replace(flight, f=flight.f * (1.0 + e))


@pytest.mark.parametrize("angle_deg", [0.0, 45.0, 90.0, 135.0])
def test_a_cg_off_the_middle_raises_no_event(logs, angle_deg):
    """At the stated CG offset (diagnosis.CG_OFFSET), between rotors and on an arm."""
    p, flight = _cg_offset_flight(logs["hover"], diagnosis.CG_OFFSET, np.radians(angle_deg))
    summary = replay.assess(p, flight).summary
    health = summary["rotor_health"]
    print(
        angle_deg,
        [(round(h["health"], 3), round(h["low"], 3), round(h["high"], 3)) for h in health],
    )
    assert min(h["health"] for h in health) < 0.95  # the offset shows
    assert all(h["low"] <= 1.0 <= h["high"] for h in health)
    assert _whole_flight(summary) == []
    assert summary["events"] == []


def test_a_healthy_reference_removes_the_cg(logs):
    """Both flights with the CG 5 % off the middle, between rotors 1 and 3: relative to the
    healthy one, the damaged-prop flight's loss stands out with a narrow interval, and a
    healthy flight reads 1."""
    angle = np.radians(0.0)
    p, ref_flight = _cg_offset_flight(logs["hover-2"], diagnosis.CG_OFFSET, angle)
    ref_summary = replay.assess(p, ref_flight).summary
    reference = {"log": "hover-2", "rotor_health": ref_summary["rotor_health"]}
    _, healthy = _cg_offset_flight(logs["hover"], diagnosis.CG_OFFSET, angle)
    summary = replay.assess(p, healthy, reference=reference).summary
    assert summary["rotor_health_reference"] == "hover-2"
    for h in summary["rotor_health"]:
        assert abs(h["health"] - 1.0) < 0.03 and h["low"] <= 1.0 <= h["high"]
        # the CG's place (5 % of the arm) is gone, its shift between flights (2 %) left
        assert h["high"] - h["low"] < 0.7 * (h["absolute"]["high"] - h["absolute"]["low"])
    _, damaged = _cg_offset_flight(logs["whole-0.85-r1"], diagnosis.CG_OFFSET, angle)
    summary = replay.assess(p, damaged, reference=reference).summary
    h = summary["rotor_health"][0]
    assert h["low"] <= 0.85 <= h["high"] and abs(h["health"] - 0.85) < 0.02
    assert _whole_flight(summary) == [1]


def test_the_cli_writes_the_health_table_and_json(logs, tmp_path):
    log = logs["whole-0.85-r1"]
    ref = logs["hover"]
    config = tmp_path / "c.yaml"
    config.write_text(log.config.text)
    out = tmp_path / "w.h5"
    result = CliRunner().invoke(
        main,
        ["replay", str(log.ulg), "--config", str(config), "-o", str(out), "--json",
         "--reference", str(ref.ulg)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["rotor_health_reference"] == str(ref.ulg)
    assert [set(h) >= {"rotor", "health", "low", "high"} for h in summary["rotor_health"]]
    rows = list(csv.DictReader((tmp_path / "w-rotor-health.csv").open()))
    assert [r["rotor"] for r in rows] == ["1", "2", "3", "4"]
    assert rows[0]["whole_flight_loss"] == "1" and rows[0]["relative_to"] == str(ref.ulg)
    events = list(csv.DictReader((tmp_path / "w-events.csv").open()))
    assert [(e["kind"], e["rotor"]) for e in events] == [(diagnosis.WHOLE_FLIGHT, "1")]
    text = CliRunner().invoke(
        main, ["replay", str(log.ulg), "--config", str(config), "-o", str(out), "--force"]
    )
    assert "whole-flight loss" in text.output and "rotor health" in text.output


def _healthy_rotors_near_one(summary: dict, faulty: set[int]) -> None:
    for h in summary["rotor_health"]:
        assert h["low"] <= 1.0 <= h["high"], h
        if h["rotor"] not in faulty:
            assert abs(h["health"] - 1.0) < 0.03, h
    assert _whole_flight(summary) == []


@pytest.mark.slow
@needs_rflymad
@pytest.mark.parametrize("case", lm.RFLYMAD_CASES, ids=[c[0] for c in lm.RFLYMAD_CASES])
def test_rflymad_healthy_before_the_failure(case):
    """Motor 1 is healthy until it fails: every rotor reads near 1 over the steady flight
    before (the failure's event and its second either side are left out)."""
    name, _, _ = case
    summary = replay.replay(lm.RFLYMAD / name, load_config(packaged_config("rflymad-hil"))).summary
    _healthy_rotors_near_one(summary, set())


@pytest.mark.slow
@needs_real
def test_shared_log_no_whole_flight_loss():
    """Its faults are events of their own (§9.6); outside them every rotor reads near 1."""
    summary = replay.replay(rl.REAL_LOG, rl.px4_quadx()).summary
    _healthy_rotors_near_one(summary, set())
