"""ArduPilot DataFlash logs (quadcap.dataflash) and outputs that stop following the mixer
(quadcap.mixer): synthetic logs written from the format's description (tests/dataflash_log.py)
with known truth, and the twenty labelled ArduCopter SITL flights of ../shared."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from dataflash_log import QUAD_X, factors, flight_log
from quadcap import dataflash, flightlog, mixer
from quadcap.config import parse_config
from quadcap.scenario import simulate
from quadcap.schema import ConfigError
from realistic_log import px4_quadx_data

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "ardupilot-sitl-motor-failure"
BOOT = 60.0
FAULT_AT = 6.0  # s of the simulation


@pytest.fixture(scope="module")
def runs():
    """Simulated px4-quadx hovers (ArduCopter's quad X motor order): healthy, and rotor 2
    lost at FAULT_AT (its output switched off)."""
    out = {}
    for name, faults in (
        ("healthy", []),
        ("lost", [{"rotor": 2, "step": {"at": FAULT_AT, "to": 0.0}}]),
    ):
        data = px4_quadx_data()
        data["faults"] = faults
        data["sim"]["duration"] = 9.0
        config = parse_config(data)
        out[name] = (config, simulate(config, seed=5))
    return out


def _events(path: Path) -> list[dict]:
    raw = flightlog.read_raw(path)
    _, events, _ = mixer.check_outputs(raw, (1, 2, 3, 4))
    return events


# ---------------------------------------------------------------- frames


@pytest.mark.parametrize("key", sorted(dataflash.FRAMES))
def test_every_frame_is_balanced(key):
    """Each frame's rotors sum to no moment at equal thrust (positions) and no yaw (spins)."""
    rotors = dataflash.frame_rotors(*key)
    angle = np.radians([a for a, _ in rotors])
    assert np.allclose([np.cos(angle).sum(), np.sin(angle).sum()], 0.0, atol=1e-9)
    assert sum(s for _, s in rotors) == 0
    assert all(0.0 <= a < 360.0 for a, _ in rotors)


def test_quad_x_and_hexa_cw_x_are_ardupilots_order():
    """QUAD/X: motor 1 front right CCW, 2 rear left CCW, 3 front left CW, 4 rear right CW (the
    data set's README, PX4's order too); HEXA/CW_X numbers clockwise from 30 deg, CCW first."""
    assert dataflash.frame_rotors(1, 1) == [(45.0, 1), (225.0, 1), (315.0, -1), (135.0, -1)]
    hexa = dataflash.frame_rotors(2, 14)
    assert [a for a, _ in hexa] == [30.0, 90.0, 150.0, 210.0, 270.0, 330.0]
    assert [s for _, s in hexa] == [1, -1, 1, -1, 1, -1]


def test_an_unknown_frame_is_refused_naming_both_parameters():
    with pytest.raises(ConfigError, match="FRAME_CLASS 1 / FRAME_TYPE 3"):
        dataflash.frame_rotors(1, 3)


def test_mixer_factors_against_ardupilots_quad_x_table():
    """AP_MotorsMatrix's quad X, as its source writes the normalised factors: roll -0.5 for
    the right-hand motors, pitch 0.5 for the front ones, yaw 0.5 for CCW."""
    expected = np.array([[-0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.5, 0.5, -0.5], [-0.5, -0.5, -0.5]])
    assert np.allclose(mixer._factors(dataflash.frame_rotors(1, 1)), expected, atol=1e-12)
    assert np.allclose(factors(QUAD_X), expected, atol=1e-12)


# ---------------------------------------------------------------- reading


def test_a_synthetic_log_reads_back_in_motor_order(tmp_path, runs):
    config, run = runs["healthy"]
    path = flight_log(tmp_path / "healthy.bin", run, float(config.airframe.f_max[0]))
    raw = flightlog.read_raw(path)
    assert raw.identity["autopilot"] == "ardupilot"
    assert raw.identity["frame"] == "QUAD/X"
    assert raw.identity["motor_channels"] == "C1 C2 C3 C4"
    assert raw.parameters["FRAME_CLASS"] == 1.0
    assert raw.parameters["MOT_THST_EXPO"] == pytest.approx(0.65)
    rates = raw.topics[("vehicle_angular_velocity", 0)]
    t = rates["timestamp"] * 1e-6 - BOOT
    x = np.asarray(run.result.x)
    i = np.searchsorted(np.asarray(run.result.time), t[5])
    assert rates["xyz[0]"][5] == pytest.approx(x[i, 4], abs=1e-6)
    assert len(raw.topics[("actuator_outputs", 0)]) == 5  # timestamp and output[0..3]
    assert any(m["text"] == "mode GUIDED" for m in raw.messages)


def test_a_parameter_change_is_one_of_the_autopilots_messages(tmp_path, runs):
    config, run = runs["lost"]
    path = flight_log(
        tmp_path / "lost.bin", run, float(config.airframe.f_max[0]), (2, FAULT_AT, "off")
    )
    raw = flightlog.read_raw(path)
    changes = [m for m in raw.messages if m["source"] == "PARM"]
    assert [(c["name"], c["value"]) for c in changes] == [("SERVO2_FUNCTION", 1.0)]
    assert changes[0]["time"] == pytest.approx(BOOT + FAULT_AT, abs=0.03)
    assert raw.parameters["SERVO2_FUNCTION"] == 34.0  # the value at the start


@pytest.mark.parametrize(
    "firmware, frame_class, why",
    [
        ("ArduPlane V4.3.0", 1, "fixed-wing"),
        ("ArduRover V4.2.0", 1, "rover"),
        ("ArduCopter V4.2.0", 6, "helicopter"),
    ],
)
def test_a_log_of_another_vehicle_is_refused_in_one_line(
    tmp_path, runs, firmware, frame_class, why
):
    config, run = runs["healthy"]
    path = flight_log(
        tmp_path / "other.bin",
        run,
        float(config.airframe.f_max[0]),
        firmware=firmware,
        frame_class=frame_class,
    )
    with pytest.raises(ConfigError, match=why) as err:
        flightlog.read_raw(path)
    assert "\n" not in str(err.value)


def test_a_file_that_is_not_a_dataflash_log_is_one_line(tmp_path):
    path = tmp_path / "noise.bin"
    path.write_bytes(np.random.default_rng(1).bytes(5000))
    with pytest.raises(ConfigError, match="noise.bin") as err:
        flightlog.read_raw(path)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- the mixer check


def test_a_healthy_flight_follows_the_mixer(tmp_path, runs):
    config, run = runs["healthy"]
    path = flight_log(tmp_path / "healthy.bin", run, float(config.airframe.f_max[0]))
    assert _events(path) == []


@pytest.mark.parametrize("kind", ["off", "held"])
@pytest.mark.parametrize("message", [True, False])
def test_a_motor_taken_from_the_mixer_is_found_at_its_onset(tmp_path, runs, kind, message):
    """Switched off or held at 1500 us from FAULT_AT: an output event on that motor alone,
    from the first output sample after it (10 Hz), with or without the parameter message. (A
    held output in the healthy run: the simulated motor of the lost run delivers nothing, so
    that run falls at once and the mixer leaves its linear range.)"""
    config, run = runs["lost" if kind == "off" else "healthy"]
    path = flight_log(
        tmp_path / f"{kind}.bin",
        run,
        float(config.airframe.f_max[0]),
        (2, FAULT_AT, kind),
        parameter_message=message,
    )
    events = _events(path)
    assert [e["rotor"] for e in events] == [2]
    onset = BOOT + FAULT_AT
    assert onset - 0.03 <= events[0]["onset"] <= onset + 0.1
    kinds = [p["kind"] for p in events[0]["phases"]]
    assert ("reassigned" in kinds) == message
    assert kind in kinds if kind == "off" else {"held", "away"} & set(kinds)
    assert "rotor 2 output not following the mixer" in events[0]["text"]


def test_departures_against_a_brute_force_count():
    """Held and off on a hand-made allocation, counted sample by sample by a plain loop."""
    rng = np.random.default_rng(3)
    n, m = 60, 4
    demand = 0.45 + 0.02 * rng.standard_normal((n, m))
    share = demand + 1e-4 * rng.standard_normal((n, m))
    output = np.round(1000.0 + 1000.0 * (0.15 + 0.8 * share))
    output[30:, 1] = 1500.0  # held
    output[45:, 3] = 1000.0  # off
    share[45:, 3] = 0.0
    alloc = mixer.Allocation(
        time=np.arange(n) * 0.1,
        output=output,
        share=share,
        demand=demand,
        attitude=np.zeros((n, m)),
        at_limit=np.zeros((n, m), dtype=bool),
        below_floor=output < 1149.0,
        resolution=1e-3,
        curve=(0.65, 0.15, 0.95, 1000.0, 2000.0),
        battery=np.ones(n),
    )
    d = mixer.departures(alloc, np.ones(n, dtype=bool))
    held = [i for i in range(2, n) if output[i, 1] == output[i - 1, 1] == output[i - 2, 1]]
    assert np.flatnonzero(d["held"][:, 1])[0] == held[0] - 2 == 30
    assert np.flatnonzero(d["off"][:, 3]).tolist() == list(range(45, n))
    assert not d["off"][:, :3].any() and not d["held"][:, [0, 2, 3]].any()


# ---------------------------------------------------------------- labelled SITL flights

LABEL = re.compile(r"^\| (\S+\.bin) \| \S+ \| ([\d ]+) \|")


def _labels() -> dict[str, list[int]]:
    readme = SHARED / "README.md"
    out = {}
    for line in readme.read_text().splitlines():
        match = LABEL.match(line)
        if match:
            out[match.group(1)] = [int(v) for v in match.group(2).split()]
    return out


@pytest.mark.shared_data("ardupilot-sitl-motor-failure")
def test_the_labelled_sitl_flights_name_exactly_their_motors():
    """Each of the twenty flights: output events on exactly the labelled motors, each within
    0.3 s of the log's own record of it (the first RCOU sample after its SERVOn_FUNCTION
    change; the README's 'first at 1500 or 1000' misses motor 5's hold at 1800, the RC5
    pass-through)."""
    labels = _labels()
    assert len(labels) == 20
    for name, motors in labels.items():
        raw = flightlog.read_raw(SHARED / name)
        _, events, _ = mixer.check_outputs(raw, tuple(range(1, 7)))
        assert sorted(e["rotor"] for e in events) == sorted(motors), name
        t_out = raw.topics[("actuator_outputs", 0)]["timestamp"] * 1e-6
        for e in events:
            change = next(
                m["time"] for m in raw.messages if m.get("name") == f"SERVO{e['rotor']}_FUNCTION"
            )
            record = t_out[np.searchsorted(t_out, change)]
            assert abs(e["onset"] - record) <= 0.3, (name, e["rotor"])


@pytest.mark.parametrize("damage", ["empty", "cut", "flipped", "ulog"])
def test_a_damaged_dataflash_log_is_one_line_or_read_and_pymavlink_prints_nothing(
    tmp_path, runs, capfd, damage
):
    """DFReader reports damage by printing (on stdout, on stderr, and from its C indexer past
    Python's streams): none of it reaches the terminal; the file is read or refused in one
    line naming it."""
    config, run = runs["healthy"]
    data = flight_log(tmp_path / "whole.bin", run, float(config.airframe.f_max[0])).read_bytes()
    if damage == "empty":
        data = b""
    elif damage == "cut":
        data = data[: len(data) // 2 + 7]
    elif damage == "flipped":
        rng = np.random.default_rng(2)
        raw = bytearray(data)
        for i in rng.integers(0, len(raw), 300):
            raw[i] = int(rng.integers(0, 256))
        data = bytes(raw)
    else:
        data = b"ULog\x01\x12\x35" + bytes(2000)
    path = tmp_path / "damaged.bin"
    path.write_bytes(data)
    capfd.readouterr()
    try:
        flightlog.read_raw(path)
    except ConfigError as exc:
        assert "damaged.bin" in str(exc) and "\n" not in str(exc)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_a_departed_output_is_commanded_the_mixers_demand(tmp_path, runs):
    """From its event's onset, the command of an output switched off is the PWM the mixer
    asked for (the outputs the simulated commands give, before the fault forced them), the
    others untouched; the log's own outputs stay for the file and the hover model."""
    config, run = runs["lost"]
    path = flight_log(
        tmp_path / "lost.bin", run, float(config.airframe.f_max[0]), (2, FAULT_AT, "off")
    )
    healthy = flightlog.read_raw(
        flight_log(tmp_path / "as-asked.bin", run, float(config.airframe.f_max[0]))
    )
    raw = flightlog.read_raw(path)
    commanded, events, _ = mixer.check_outputs(raw, (1, 2, 3, 4))
    t = raw.topics[("actuator_outputs", 0)]["timestamp"] * 1e-6
    after = t >= events[0]["onset"]
    asked = healthy.topics[("actuator_outputs", 0)]
    got = commanded.topics[("actuator_outputs", 0)]
    assert np.abs(got["output[1]"][after] - asked["output[1]"][after]).max() <= 2.0  # us
    assert np.all(raw.topics[("actuator_outputs", 0)]["output[1]"][after] == 1000.0)
    for k in (0, 2, 3):
        assert np.array_equal(
            got[f"output[{k}]"], raw.topics[("actuator_outputs", 0)][f"output[{k}]"]
        )


def test_the_report_lists_the_outputs_and_the_autopilots_messages(tmp_path, runs):
    """A replay without a config of an output held at 1500 us: its output event in the summary,
    the events CSV's row and the report's table beside the autopilot's mode."""
    from quadcap import replay, report

    config, run = runs["healthy"]
    path = flight_log(
        tmp_path / "held.bin", run, float(config.airframe.f_max[0]), (2, FAULT_AT, "held")
    )
    result = replay.replay(path, None)
    assert [e["rotor"] for e in result.summary["output_events"]] == [2]
    out = tmp_path / "held.h5"
    replay.write_results(result, out)
    page = report.write_report([out], tmp_path / "held.html", [])[0].read_text()
    assert "Outputs and the autopilot" in page and "rotor 2 output not following the mixer" in page
    assert "mode GUIDED" in page
