"""Outputs that stop following PX4's mixer (quadcap.mixer.px4_allocation): synthetic PX4 logs
with known truth (tests/synthetic_log.py, tests/realistic_log.py, written with the demands PX4's
mixer allocates to their outputs) and the real PX4 logs of ../shared, whose faults are injected
downstream of the outputs (the outputs follow the mixer: no output event)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from quadcap import flightlog, mixer
from quadcap.config import named_config, parse_config
from quadcap.scenario import simulate
from realistic_log import LOG_NOISE, LOG_RATES, REAL_LOG, px4_quadx_data, realistic_noise
from synthetic_log import BOOT_OFFSET, LogPlan, topics_from_run, write_ulog

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
RFLYMAD = sorted((SHARED / "rflymad-hil-motor-failure").glob("*.ulg"))
FAULT_AT = 5.0  # s of the simulation


def _geometry(config) -> list[tuple[float, float, int, float]]:
    rotors = [config.airframe.rotors[r - 1] for r in config.log.motors]
    return [(r.angle, r.arm, r.spin, r.k_mu) for r in rotors]


@pytest.fixture(scope="module")
def hovers():
    """Simulated px4-quadx hovers: one in the packaged motor order, one with its outputs
    driving the rotors in another order, one with the realistic log's motion noise."""
    out = {}
    for name, motors in (("quad-x", [1, 2, 3, 4]), ("reordered", [3, 1, 4, 2])):
        data = px4_quadx_data()
        data["faults"], data["sim"]["duration"] = [], 9.0
        data["log"]["motors"] = motors
        config = parse_config(data)
        out[name] = (config, simulate(config, seed=3))
    data = px4_quadx_data()
    data["faults"], data["sim"]["duration"] = [], 9.0
    config = parse_config(data)
    out["realistic"] = (config, simulate(config, seed=4, noise=realistic_noise(config, 4)))
    return out


def _check(tmp_path: Path, case, commands="actuator_outputs", fault=None, realistic=False):
    """(events, check, output stamps s of the log clock) of the case's log with `fault`
    (output k, "held" or "min") from FAULT_AT on."""
    config, run = case
    plan = LogPlan(commands=commands, motors=tuple(config.log.motors), seed=11)
    plan.allocation = mixer.px4_factors(_geometry(config))
    if realistic:
        plan.rates, plan.noise = dict(LOG_RATES), dict(LOG_NOISE)
    topics = topics_from_run(run, plan)
    key = ("actuator_outputs", 0) if commands == "actuator_outputs" else ("actuator_motors", 0)
    columns = topics[key][1]
    field = "output" if commands == "actuator_outputs" else "control"
    stamps = columns["timestamp"] * 1e-6
    if fault is not None:
        k, kind = fault
        rows = np.flatnonzero(stamps >= BOOT_OFFSET + FAULT_AT)
        value = columns[field][rows[0], k] if kind == "held" else 0.0
        if kind == "min" and commands == "actuator_outputs":
            value = plan.pwm[0]
        columns[field][rows, k] = value
    parameters = {"PWM_MAIN_MIN": 1000, "PWM_MAIN_MAX": 2000, "THR_MDL_FAC": plan.fac}
    path = write_ulog(tmp_path / "px4.ulg", topics, parameters, {"sys_name": "PX4"})
    raw = flightlog.read_raw(path)
    _, events, check = mixer.check_outputs(raw, config.log.motors, config)
    return events, check, stamps


# ---------------------------------------------------------------- the mixer


def test_quad_x_factors_are_px4s_table():
    """PX4's quad X table (MultirotorMixer, 1.12): roll -+0.707, pitch +-0.707, yaw +-1,
    thrust 1, motor 1 front right CCW."""
    config = named_config("px4-quadx")
    factors = mixer.px4_factors(_geometry(config))
    s = np.sqrt(0.5)
    expected = [[1, -s, s, 1], [1, s, -s, 1], [1, s, s, -1], [1, -s, -s, -1]]
    assert np.allclose(factors, expected, atol=1e-9)


def test_hexa_x_factors_are_px4s_table():
    """PX4's hexa X table: roll -+1 and -+0.5, pitch 0 and +-0.866, yaw +-1."""
    angles, spins = (90, 270, 330, 150, 30, 210), (-1, 1, -1, 1, 1, -1)
    factors = mixer.px4_factors([(a, 0.25, s, 0.016) for a, s in zip(angles, spins, strict=True)])
    roll = -np.sin(np.radians(angles))
    assert np.allclose(factors[:, 1], roll, atol=1e-9)
    assert np.allclose(factors[:, 2], np.cos(np.radians(angles)), atol=1e-9)
    assert np.allclose(factors[:, 3], spins) and np.allclose(factors[:, 0], 1.0)


def test_a_frame_without_roll_is_refused():
    with pytest.raises(mixer.ConfigError, match="cannot make roll, pitch and yaw"):
        mixer.px4_factors([(0.0, 0.2, 1, 0.01), (180.0, 0.2, -1, 0.01)] * 2)


# ---------------------------------------------------------------- synthetic truth


@pytest.mark.parametrize("name", ["quad-x", "reordered", "realistic"])
@pytest.mark.parametrize("commands", ["actuator_outputs", "actuator_motors"])
def test_outputs_that_follow_the_mixer_raise_nothing(tmp_path, hovers, name, commands):
    events, check, _ = _check(tmp_path, hovers[name], commands, realistic=name == "realistic")
    assert events == []
    assert check["source"].startswith("PX4's mixer on its logged")
    assert abs(check["gain"] - 1.0) < 1e-3


@pytest.mark.parametrize("name", ["quad-x", "reordered", "realistic"])
@pytest.mark.parametrize("output", [0, 2])
@pytest.mark.parametrize("kind", ["held", "min"])
def test_a_forced_output_is_found_alone_at_its_time(tmp_path, hovers, name, output, kind):
    """An output held at its value, or set to its minimum, from FAULT_AT: that motor alone,
    from its first forced sample (the rotor it drives, by log.motors)."""
    config = hovers[name][0]
    events, _, stamps = _check(
        tmp_path, hovers[name], fault=(output, kind), realistic=name == "realistic"
    )
    assert [e["rotor"] for e in events] == [config.log.motors[output]]
    first = stamps[stamps >= BOOT_OFFSET + FAULT_AT][0]
    step = float(np.median(np.diff(stamps)))
    assert abs(events[0]["onset"] - first) <= step
    kinds = {p["kind"] for p in events[0]["phases"]}
    assert kinds <= {"held", "away"} and kinds


@pytest.mark.parametrize("kind", ["held", "min"])
def test_a_forced_normalised_output_is_found(tmp_path, hovers, kind):
    """PX4 >= 1.14: actuator_motors beside vehicle_torque_setpoint and vehicle_thrust_setpoint."""
    events, check, stamps = _check(tmp_path, hovers["quad-x"], "actuator_motors", (1, kind))
    assert [e["rotor"] for e in events] == [2]
    assert "vehicle_torque_setpoint" in check["source"]
    first = stamps[stamps >= BOOT_OFFSET + FAULT_AT][0]
    assert abs(events[0]["onset"] - first) <= float(np.median(np.diff(stamps)))


def test_a_log_without_demands_passes_unchanged(tmp_path, hovers):
    config, run = hovers["quad-x"]
    topics = topics_from_run(run, LogPlan(motors=tuple(config.log.motors)))
    raw = flightlog.read_raw(write_ulog(tmp_path / "bare.ulg", topics, {}, {"sys_name": "PX4"}))
    out, events, check = mixer.check_outputs(raw, config.log.motors, config)
    assert out is raw and events == [] and check["source"] is None
    assert "actuator_controls_0" in check["why"]
    assert mixer.check_outputs(raw, config.log.motors)[2]["source"] is None


# ---------------------------------------------------------------- real logs (negative controls)


def _scatter(path, config) -> tuple[list, dict, float]:
    """(events, check, the largest healthy residual over the rows where the allocation is
    linear, in units of the residual's scatter)."""
    raw = flightlog.read_raw(path)
    _, events, check = mixer.check_outputs(raw, config.log.motors, config)
    alloc, _ = mixer.px4_allocation(raw, _geometry(config), config.log)
    first, last = flightlog.flight_window(raw)
    usable = (alloc.time >= first) & (alloc.time <= last) & alloc.linear
    residual = alloc.share - check["gain"] * alloc.demand
    return events, check, float(np.abs(residual[usable]).max() / check["scatter"])


@pytest.mark.shared_data("rflymad-hil-motor-failure")
@pytest.mark.parametrize("index", range(7))
def test_rflymad_outputs_follow_the_mixer(index):
    """PX4 v1.12.3 in the loop: the motor fault is CopterSim's, after the output, so no output
    event. The residual's scatter is the PWM's 1 us step (0.00032 of full thrust: the step's
    share at hover, 0.00086, over sqrt 12), its largest excursion 2.3-2.4 times that."""
    events, check, excursion = _scatter(RFLYMAD[index], named_config("rflymad-hil"))
    assert events == []
    assert check["source"] == "PX4's mixer on its logged actuator_controls_0"
    assert 0.0002 < check["scatter"] < 0.0005 and excursion < 3.0
    assert abs(check["gain"] - 1.0) < 0.005


@pytest.mark.shared_data("px4-quadx-rotor-faults")
def test_px4_quadx_outputs_follow_the_mixer():
    """The shared PX4 log keeps actuator_controls_0 at 20 Hz and the outputs at 10 Hz, 12-20 ms
    apart: the interpolated demands scatter by 0.026 of full thrust, and no output event."""
    events, check, excursion = _scatter(REAL_LOG, named_config("px4-quadx"))
    assert events == []
    assert 0.015 < check["scatter"] < 0.04 and excursion < mixer.Z_AWAY
