"""PX4 v1.12 logs in quadcap.flightlog: PWM limits left unset per output, the release name,
stopped motors and the thrust dead band, battery compensation, the set-points, hover-thrust
estimate and specific force on the clock; then the real logs (RflyMAD HIL, the shared folder)."""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from quadcap import flightlog, replay
from quadcap.config import ThrustModel, load_config, parse_config
from quadcap.formats import replay as fmt
from quadcap.scenario import simulate
from quadcap.schema import ConfigError, packaged_config, read_yaml
from quadcap.variants import THRUST_MODELS
from synthetic_log import BOOT_OFFSET, LogPlan, quaternion_from_euler, topics_from_run, write_ulog

DATA = Path(__file__).resolve().parents[1].parent / "shared/data"
RFLYMAD = DATA / "rflymad-hil-motor-failure"
SHARED_LOG = DATA / "px4-quadx-rotor-faults"
RFLYMAD_LOGS = sorted(RFLYMAD.glob("*.ulg"))
# Fault on motor 1 recorded at (s, log clock), from the data set's README.
RFLYMAD_FAULT = {1: 58.059, 2: 54.307, 3: 54.416, 4: 54.371, 5: 54.125, 6: 54.511, 7: 54.617}
RFLYMAD_CURVE = {"model": "rotor_speed", "c_t": 1.6575e-5, "a": 1197.53, "b": 238.2}
needs_rflymad = pytest.mark.shared_data("rflymad-hil-motor-failure")
needs_shared = pytest.mark.shared_data("px4-quadx-rotor-faults")


def quad_data(duration: float = 6.0, psi: float = 0.0) -> dict:
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = []
    data["sim"]["duration"] = duration
    data["sim"]["initial_state"] = {"phi": 0.0, "theta": 0.0, "psi": psi, "h": 10.0}
    return data


def stamps(t0: float, t1: float, rate: float) -> np.ndarray:
    """Microseconds of the log clock from t0 to t1 s at `rate` Hz."""
    return np.round(np.arange(t0, t1, 1.0 / rate) * 1e6).astype(np.uint64)


def held(time: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Brute-force zero-order hold: the last sample at or before each tick, NaN before."""
    out = np.full((len(time), *values.shape[1:]), np.nan)
    for i, ti in enumerate(time):
        before = np.flatnonzero(t <= ti)
        if before.size:
            out[i] = values[before[-1]]
    return out


@pytest.fixture(scope="module")
def yaw_run():
    """A 6 s hover at psi = 3.1 rad (the logged yaw wraps through +-pi)."""
    data = quad_data(psi=3.1)
    return data, simulate(parse_config(data), seed=3)


def write(run, directory: Path, extra=None, parameters=None, plan=None) -> Path:
    """A synthetic ULog of `run` plus the `extra` topics ({(topic, 0): (fields, columns)})."""
    topics = topics_from_run(run, plan or LogPlan(seed=4))
    topics.update(extra or {})
    if parameters is None:
        parameters = {"PWM_MAIN_MIN": 1000, "PWM_MAIN_MAX": 2000, "THR_MDL_FAC": 0.3}
    return write_ulog(directory / "log.ulg", topics, parameters, {"sys_name": "PX4"})


def aligned(path: Path, data: dict, **log):
    config = parse_config(data)
    settings = replace(config.log, **log) if log else config.log
    return flightlog.align(flightlog.read_raw(path), settings, config.airframe.f_max)


def hand_rotor_speed(command: np.ndarray, c_t: float, a: float, b: float, ratio=1.0):
    s = np.clip((command - 1000.0) / 1000.0, 0.0, 1.0)
    return c_t * np.maximum(a * s * ratio + b, 0.0) ** 2


# ---------------------------------------------------------------- PWM limits, release name


def test_unset_per_output_pwm_falls_back_per_bound(yaw_run, tmp_path):
    """PX4 v1.12: PWM_MAIN_MIN<n>/MAX<n> = -1 is unset. Outputs 1-2 unset (global 1000/2000),
    output 3 sets only its max (2000, min from the global), output 4 sets both (= 1000/2000):
    every output gets 1000/2000 and f equals the config's 1000/2000 exactly; each source says
    which parameters were used."""
    data, run = yaw_run
    parameters = {"PWM_MAIN_MIN": 1000, "PWM_MAIN_MAX": 2000, "PWM_MAIN_MIN4": 1000}
    parameters |= {f"PWM_MAIN_MIN{n}": -1 for n in (1, 2, 3)}
    parameters |= {f"PWM_MAIN_MAX{n}": -1 for n in (1, 2)} | {"PWM_MAIN_MAX3": 2000}
    parameters |= {"PWM_MAIN_MAX4": 2000, "PWM_MIN": 1200, "PWM_MAX": 1800}
    ulg = write(run, tmp_path, parameters=parameters)
    from_log = aligned(ulg, data)
    from_config = aligned(ulg, data, pwm_from_log=False)
    assert from_log.thrust_info["pwm_min"] == [1000.0] * 4
    assert from_log.thrust_info["pwm_max"] == [2000.0] * 4
    assert from_log.thrust_info["pwm_source"] == [
        "log parameters PWM_MAIN_MIN, PWM_MAIN_MAX",
        "log parameters PWM_MAIN_MIN, PWM_MAIN_MAX3",
        "log parameters PWM_MAIN_MIN4, PWM_MAIN_MAX4",
    ]
    assert from_config.thrust_info["pwm_source"] == ["config"]
    np.testing.assert_array_equal(from_log.f, from_config.f)


def test_pwm_bounds_fall_through_to_older_parameters_and_the_config(yaw_run, tmp_path):
    """Only PWM_MIN set (1100): min from it, max from the config's 2000; f follows 1100..2000."""
    data, run = yaw_run
    ulg = write(run, tmp_path, parameters={"PWM_MAIN_MIN1": -1, "PWM_MIN": 1100})
    flight = aligned(ulg, data)
    assert flight.thrust_info["pwm_min"] == [1100.0] * 4
    assert flight.thrust_info["pwm_max"] == [2000.0] * 4
    assert flight.thrust_info["pwm_source"] == ["log parameter PWM_MIN, config max"]
    s = np.clip((flight.command - 1100.0) / 900.0, 0.0, 1.0)
    np.testing.assert_allclose(flight.f, 1.105e-5 * np.maximum(1148.0 * s - 141.4, 0) ** 2)


def test_every_output_unset_and_no_global_is_the_config(yaw_run, tmp_path):
    data, run = yaw_run
    unset = {f"PWM_MAIN_{b}{n}": -1 for b in ("MIN", "MAX") for n in range(1, 9)}
    flight = aligned(write(run, tmp_path, parameters=unset), data)
    assert flight.thrust_info["pwm_source"] == ["config"]


@pytest.mark.parametrize(
    ("value", "name"),
    [
        (0x010C0300, "v1.12.3 (dev)"),
        (0x010C03FF, "v1.12.3"),
        (0x010D02C0, "v1.13.2 (RC)"),
        (0x010D02C1, "v1.13.2 (RC)"),
        (0x010E0080, "v1.14.0 (beta)"),
        (0x02000041, "v2.0.0 (alpha)"),
        (0x0001003F, "v0.1.0 (dev)"),
        (0, None),
        (None, None),
        ("v1.12.3", None),
    ],
)
def test_release_name(value, name):
    assert flightlog.release_name(value) == name


# ---------------------------------------------------------------- stopped rotors


def test_curve_below_its_dead_band_is_zero():
    """RflyMAD's curve: 0.9405 N at s = 0 (c_t b^2), 0 with stop_below 0.05 below s = 0.05,
    c_t (0.05 a + b)^2 = 1.4727 N at s = 0.05 (the band is open at its top)."""
    s = np.array([[0.0], [0.049], [0.05], [1.0]])
    f_max = np.array([34.166])
    plain = ThrustModel("rotor_speed", {"c_t": 1.6575e-5, "a": 1197.53, "b": 238.2})
    dead = replace(plain, stop_below=0.05)
    curve = [0.940453, 1.460873, 1.472682, 34.166389]  # c_t (a s + b)^2 by hand
    np.testing.assert_allclose(
        flightlog.thrust(plain, s, f_max, plain.parameters)[:, 0], curve, rtol=1e-6
    )
    np.testing.assert_allclose(
        flightlog.thrust(dead, s, f_max, dead.parameters)[:, 0], [0.0, 0.0, *curve[2:]], rtol=1e-6
    )


# Each thrust model's curve written out by hand: (config keys, f(s, f_max, V / V_ref)).
HAND_CURVES = {
    "thr_mdl_fac": (
        {"fac": 0.3, "f_max": None},
        lambda s, f_max, r: f_max * (0.7 * s + 0.3 * s**2) * r**2,
    ),
    "rotor_speed": (
        {"c_t": 1.6575e-5, "a": 1197.53, "b": 238.2},
        lambda s, f_max, r: 1.6575e-5 * np.maximum(1197.53 * s * r + 238.2, 0.0) ** 2,
    ),
    "ardupilot": (
        {"expo": 0.65, "spin_min": 0.15, "spin_max": 0.95},
        lambda s, f_max, r: (
            f_max
            * (
                0.35 * (np.clip((s - 0.15) / 0.8, 0.0, 1.0) * r)
                + 0.65 * (np.clip((s - 0.15) / 0.8, 0.0, 1.0) * r) ** 2
            )
        ),
    ),
}


def test_the_ardupilot_curve_inverts_arducopters_output():
    """ArduCopter's output for a thrust share T (tests/dataflash_log.pwm_of_share, the mixer's
    forward direction: the root of (1 - e) a + e a^2 = T on spin_min .. spin_max) read back
    by the ardupilot model gives f_max T, to the PWM's rounding."""
    from dataflash_log import pwm_of_share

    share = np.linspace(0.0, 1.0, 21)
    s = (pwm_of_share(share) - 1000.0) / 1000.0
    parameters = {"expo": 0.65, "spin_min": 0.15, "spin_max": 0.95}
    f = flightlog.thrust(
        ThrustModel("ardupilot", parameters), s[:, None], np.array([[5.0]]), parameters
    )
    np.testing.assert_allclose(f[:, 0], 5.0 * share, atol=1e-12)


def test_every_thrust_model_is_its_curve():
    """Each entry of variants.THRUST_MODELS against its curve by hand, with and without battery
    compensation, through flightlog.thrust (a new model needs its line in HAND_CURVES)."""
    assert set(HAND_CURVES) == set(THRUST_MODELS)
    s = np.linspace(0.0, 1.0, 11)[:, None]
    f_max = np.array([[6.125, 5.0]])
    ratio = np.linspace(0.9, 1.1, 11)[:, None]
    for name, (parameters, hand) in HAND_CURVES.items():
        model = ThrustModel(name, parameters)
        for r in (1.0, ratio):
            f = flightlog.thrust(model, s, f_max, parameters, r)
            np.testing.assert_allclose(f, hand(s, f_max, r), rtol=1e-14)


@pytest.mark.parametrize(
    ("thrust", "message"),
    [
        (
            {"model": "quadratic", "c_t": 1e-5, "a": 1148.0, "b": 0.0},
            r"^log\.thrust\.model: 'quadratic' is now called rotor_speed \(.*\); expected one of",
        ),
        (
            {"model": "rotor_speed", "c_t": 1e-5, "a": 1148.0},
            r"^log\.thrust\.b: missing \(required by the rotor_speed model\)$",
        ),
        (
            {"model": "thr_mdl_fac", "c_t": 1e-5},
            r"^log\.thrust\.c_t: a key of the rotor_speed thrust model, not of thr_mdl_fac ",
        ),
    ],
)
def test_thrust_keys_follow_the_chosen_model(thrust, message):
    data = quad_data()
    data["log"]["thrust"] = thrust
    with pytest.raises(ConfigError, match=message):
        parse_config(data)


def test_disarmed_motor_gives_no_thrust(tmp_path):
    """2 s on the ground at PWM 900 (min 1000) inside the window: 0 N there although the curve
    (b > 0) gives 0.94 N at zero throttle; in flight f is the curve of the logged PWM."""
    data = quad_data()
    data["log"]["thrust"] = dict(RFLYMAD_CURVE)
    run = simulate(parse_config(data), seed=3)
    plan = LogPlan(seed=4, ground=2.0, rotor_speed=(1.6575e-5, 1197.53, 238.2))
    ulg = write(run, tmp_path, plan=plan)
    flight = aligned(ulg, data, start=BOOT_OFFSET + 0.5, end=BOOT_OFFSET + 4.0)
    disarmed = flight.command == 900.0
    assert disarmed[:, 0].sum() > 100 and (~disarmed).sum() > 100
    assert np.all(flight.f[disarmed] == 0.0)
    expected = hand_rotor_speed(flight.command, 1.6575e-5, 1197.53, 238.2)
    np.testing.assert_allclose(flight.f[~disarmed], expected[~disarmed], rtol=1e-12)


def test_stopped_normalised_motor_gives_no_thrust(yaw_run, tmp_path):
    """actuator_motors logs a stopped motor as NaN: 0 N even where the curve has f(0) > 0."""
    data, run = yaw_run
    data = copy.deepcopy(data)
    data["log"]["thrust"] = dict(RFLYMAD_CURVE)
    raw = flightlog.read_raw(write(run, tmp_path, plan=LogPlan(seed=4, commands="actuator_motors")))
    raw.topics[("actuator_motors", 0)]["control[1]"][:50] = np.nan
    config = parse_config(data)
    flight = flightlog.align(raw, config.log, config.airframe.f_max)
    stopped = np.isnan(flight.command)
    assert stopped[:, 1].any() and not stopped[:, [0, 2, 3]].any()
    assert np.all(flight.f[stopped] == 0.0)
    s = np.clip(flight.command, 0.0, 1.0)
    expected = 1.6575e-5 * (1197.53 * s + 238.2) ** 2
    np.testing.assert_allclose(flight.f[~stopped], expected[~stopped], rtol=1e-12)


@pytest.mark.parametrize(
    ("thrust", "message"),
    [
        ({"stop_below": 1.0}, r"^log\.thrust\.stop_below: expected a number < 1, got 1\.0$"),
        ({"stop_below": -0.1}, r"^log\.thrust\.stop_below: expected a number >= 0, got -0\.1$"),
        ({"voltage": 0}, r"^log\.thrust\.voltage: expected a number > 0, got 0$"),
        ({"voltage": "16 V"}, r"^log\.thrust\.voltage: expected a number, got '16 V'$"),
    ],
)
def test_bad_new_thrust_keys(thrust, message):
    data = quad_data()
    data["log"]["thrust"].update(thrust)
    with pytest.raises(ConfigError, match=message):
        parse_config(data)


# ---------------------------------------------------------------- battery voltage


def battery_topic(t_us: np.ndarray, volts: np.ndarray) -> dict:
    fields = [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "voltage_filtered_v")]
    columns = {"timestamp": t_us, "voltage_v": volts + 0.3, "voltage_filtered_v": volts}
    return {("battery_status", 0): (fields, columns)}


@pytest.fixture(scope="module")
def battery_log(yaw_run, tmp_path_factory):
    """The hover log plus battery_status at 5 Hz from 2 s into the flight, 16.8 V falling to
    14.8 V (voltage_v reads 0.3 V above the filtered value, which wins)."""
    _, run = yaw_run
    t_us = stamps(BOOT_OFFSET + 2.0, BOOT_OFFSET + 6.0, 5.0)
    volts = np.linspace(16.8, 14.8, len(t_us)).astype(np.float32).astype(float)
    return write(run, tmp_path_factory.mktemp("battery"), battery_topic(t_us, volts)), t_us, volts


def test_voltage_is_held_on_the_clock(yaw_run, battery_log):
    data, _ = yaw_run
    ulg, t_us, volts = battery_log
    flight = aligned(ulg, data)
    expected = held(flight.time, t_us * 1e-6, volts)
    assert np.isnan(expected[0]) and np.isfinite(expected[-1])
    np.testing.assert_array_equal(flight.voltage, expected)
    assert flight.thrust_info["voltage_applied"] is False  # no log.thrust.voltage
    assert flight.thrust_info["voltage_source"] == "battery_status.voltage_filtered_v"


def test_rotor_speed_compensation_scales_the_throttle_term(yaw_run, battery_log, tmp_path):
    """w = a s V / V_ref + b where V is logged; the uncompensated curve before it; and f is
    bit-identical to a log without battery_status when log.thrust.voltage is absent."""
    data, run = yaw_run
    ulg, _, _ = battery_log
    plain = aligned(ulg, data)
    without_battery = aligned(write(run, tmp_path), data)
    np.testing.assert_array_equal(plain.f, without_battery.f)
    assert np.all(np.isnan(without_battery.voltage))

    data = copy.deepcopy(data)
    data["log"]["thrust"]["voltage"] = 16.0
    flight = aligned(ulg, data)
    known = np.isfinite(flight.voltage)
    ratio = np.where(known, flight.voltage / 16.0, 1.0)[:, None]
    np.testing.assert_allclose(
        flight.f, hand_rotor_speed(flight.command, 1.105e-5, 1148.0, -141.4, ratio), rtol=1e-12
    )
    np.testing.assert_array_equal(flight.f[~known], plain.f[~known])
    assert flight.thrust_info["voltage_applied"] is True
    assert flight.thrust_info["voltage_rows"] == known.sum()
    # and with voltage given but no battery in the log: uncompensated, and said so
    none = aligned(write(run, tmp_path), data)
    np.testing.assert_array_equal(none.f, plain.f)
    assert none.thrust_info["voltage_applied"] is False
    assert none.thrust_info["voltage_source"] is None


def test_thr_mdl_fac_compensation_scales_the_thrust(yaw_run, battery_log):
    data, _ = yaw_run
    ulg, _, _ = battery_log
    data = copy.deepcopy(data)
    data["log"]["thrust"] = {"model": "thr_mdl_fac", "fac": 0.3}
    plain = aligned(ulg, data)
    data["log"]["thrust"]["voltage"] = 15.2
    flight = aligned(ulg, data)
    ratio = np.where(np.isfinite(flight.voltage), flight.voltage / 15.2, 1.0)
    np.testing.assert_allclose(flight.f, plain.f * ratio[:, None] ** 2, rtol=1e-12)
    assert np.any(ratio > 1.05) and np.any(ratio < 0.98)


# ---------------------------------------------------------------- set-points and sensors


@pytest.fixture(scope="module")
def setpoint_log(yaw_run, tmp_path_factory):
    """The hover log plus set-point, hover-thrust and sensor_combined topics with known values:
    the yaw set-point -3.1 rad (the measured yaw ~ +3.1: the branch 2 pi up), z NaN in the
    first half, hover_thrust invalid in its first quarter, the accelerometer a linear function
    of its own sample time (timestamp + 1 ms), with rows whose relative stamp is invalid."""
    _, run = yaw_run
    start = BOOT_OFFSET + 1.0
    att_us = stamps(start, BOOT_OFFSET + 6.0, 50.0)
    n = len(att_us)
    euler = np.column_stack([0.02 * np.sin(np.arange(n)), 0.01 * np.ones(n), -3.1 * np.ones(n)])
    rate_us = stamps(start + 0.3, BOOT_OFFSET + 6.0, 100.0)
    rates = np.column_stack([np.linspace(-1, 1, len(rate_us)) * k for k in (1.0, 2.0, 3.0)])
    pos_us = stamps(start + 0.1, BOOT_OFFSET + 6.0, 10.0)
    z = np.where(np.arange(len(pos_us)) < len(pos_us) // 2, np.nan, -10.0)
    vz = np.linspace(0.5, -0.5, len(pos_us))
    hte_us = stamps(start, BOOT_OFFSET + 6.0, 10.0)
    valid = (np.arange(len(hte_us)) >= len(hte_us) // 4).astype(np.uint8)
    hover = np.linspace(0.5, 0.6, len(hte_us))
    acc_us = stamps(BOOT_OFFSET + 0.5, BOOT_OFFSET + 5.5, 220.0)
    relative = np.full(len(acc_us), 1000, dtype=np.int32)
    relative[::7] = flightlog.RELATIVE_TIMESTAMP_INVALID
    t_acc = (acc_us + relative.astype(float)) * 1e-6

    def accel(t):
        return np.column_stack([t - 20.0, 2.0 * (t - 20.0), -9.8 + 0.1 * (t - 20.0)])

    acc = np.where((relative == flightlog.RELATIVE_TIMESTAMP_INVALID)[:, None], 1e3, accel(t_acc))
    extra = {
        ("vehicle_attitude_setpoint", 0): (
            [("uint64_t", "timestamp"), ("float[4]", "q_d")],
            {"timestamp": att_us, "q_d": quaternion_from_euler(euler)},
        ),
        ("vehicle_rates_setpoint", 0): (
            [("uint64_t", "timestamp"), ("float", "roll"), ("float", "pitch"), ("float", "yaw")],
            {"timestamp": rate_us, "roll": rates[:, 0], "pitch": rates[:, 1], "yaw": rates[:, 2]},
        ),
        ("vehicle_local_position_setpoint", 0): (
            [("uint64_t", "timestamp"), ("float", "z"), ("float", "vz")],
            {"timestamp": pos_us, "z": z, "vz": vz},
        ),
        ("hover_thrust_estimate", 0): (
            [("uint64_t", "timestamp"), ("float", "hover_thrust"), ("bool", "valid")],
            {"timestamp": hte_us, "hover_thrust": hover, "valid": valid},
        ),
        ("sensor_combined", 0): (
            [
                ("uint64_t", "timestamp"),
                ("float[3]", "gyro_rad"),
                ("int32_t", "accelerometer_timestamp_relative"),
                ("float[3]", "accelerometer_m_s2"),
            ],
            {
                "timestamp": acc_us,
                "gyro_rad": np.zeros((len(acc_us), 3)),
                "accelerometer_timestamp_relative": relative,
                "accelerometer_m_s2": acc,
            },
        ),
    }
    ulg = write(run, tmp_path_factory.mktemp("setpoints"), extra)
    f32 = {k: v.astype(np.float32).astype(float) for k, v in dict(euler=euler, rates=rates).items()}
    return ulg, dict(
        att=(att_us * 1e-6, f32["euler"]),
        rates=(rate_us * 1e-6, f32["rates"]),
        pos=(pos_us * 1e-6, np.column_stack([-z, -vz.astype(np.float32)])),
        hover=(hte_us * 1e-6, np.where(valid != 0, hover.astype(np.float32), np.nan)),
        accel=accel,
        acc_span=tuple(t_acc[relative != flightlog.RELATIVE_TIMESTAMP_INVALID][[0, -1]]),
    )


def test_setpoints_on_the_clock(yaw_run, setpoint_log):
    data, _ = yaw_run
    ulg, truth = setpoint_log
    flight = aligned(ulg, data)
    ref, time, psi = flight.reference, flight.time, flight.x[:, 2]
    assert ref.shape == (len(time), 8)
    t_att, euler = truth["att"]
    expected = held(time, t_att, euler)
    np.testing.assert_allclose(ref[:, :2], expected[:, :2], atol=1e-6)
    # yaw: the 2 pi branch of the set-point nearest the measured yaw, by search
    branches = expected[:, 2:3] + 2 * np.pi * np.arange(-3, 4)[None, :]
    best = branches[np.arange(len(time)), np.argmin(np.abs(branches - psi[:, None]), axis=1)]
    np.testing.assert_allclose(ref[:, 2], best, atol=1e-6)
    after = np.isfinite(expected[:, 2])
    assert np.all(np.abs(ref[after, 2] - (2 * np.pi - 3.1)) < 1e-5)  # measured yaw ~ +3.1
    assert np.isnan(ref[~after, :3]).all() and (~after).sum() > 10  # nothing before the first
    t_rate, rates = truth["rates"]
    np.testing.assert_allclose(ref[:, 4:7], held(time, t_rate, rates), atol=1e-6)
    t_pos, hv = truth["pos"]
    np.testing.assert_allclose(ref[:, [3, 7]], held(time, t_pos, hv), atol=1e-6)
    assert np.isnan(ref[:, 3]).sum() > 100 and np.isfinite(ref[:, 3]).sum() > 100  # NaN z kept


def test_older_attitude_setpoint_fields(yaw_run, tmp_path):
    """Logs before q_d: roll_body, pitch_body, yaw_body."""
    data, run = yaw_run
    t_us = stamps(BOOT_OFFSET + 1.0, BOOT_OFFSET + 6.0, 20.0)
    n = len(t_us)
    columns = {"timestamp": t_us, "roll_body": np.full(n, 0.1), "pitch_body": np.full(n, -0.2)}
    columns["yaw_body"] = np.full(n, 3.0)
    fields = [("uint64_t", "timestamp")] + [("float", k) for k in list(columns)[1:]]
    ulg = write(run, tmp_path, {("vehicle_attitude_setpoint", 0): (fields, columns)})
    ref = aligned(ulg, data).reference
    rows = np.isfinite(ref[:, 0])
    np.testing.assert_allclose(ref[rows, :3], [[0.1, -0.2, 3.0]] * rows.sum(), atol=1e-6)
    assert np.isnan(ref[:, 3:]).all()


def test_hover_thrust_and_specific_force(yaw_run, setpoint_log):
    data, _ = yaw_run
    ulg, truth = setpoint_log
    flight = aligned(ulg, data)
    t_hover, hover = truth["hover"]
    expected = held(flight.time, t_hover, hover[:, None])[:, 0]
    np.testing.assert_allclose(flight.hover_thrust, expected, atol=1e-7)
    assert np.isnan(expected).sum() > 50 and np.isfinite(expected).sum() > 500
    lo, hi = truth["acc_span"]
    inside = (flight.time >= lo) & (flight.time <= hi)
    np.testing.assert_allclose(
        flight.specific_force[inside], truth["accel"](flight.time[inside]), atol=2e-5
    )
    assert np.isnan(flight.specific_force[~inside]).all() and (~inside).sum() > 50


def test_logs_without_the_new_topics_give_nan(yaw_run, tmp_path):
    """A log without set-points, battery, hover-thrust estimate or accelerometer (the ULog and
    its ulog2csv folder): the new arrays are NaN, and x and f are those of the ULog."""
    from pyulog.ulog2csv import convert_ulog2csv

    data, run = yaw_run
    ulg = write(run, tmp_path)
    folder = tmp_path / "csv"
    folder.mkdir()
    convert_ulog2csv(str(ulg), None, str(folder), ",", None, None)
    for flight in (aligned(ulg, data), aligned(folder, data)):
        for array in (flight.voltage, flight.reference, flight.hover_thrust):
            assert np.isnan(array).all()
        assert np.isnan(flight.specific_force).all()
    a, b = aligned(ulg, data), aligned(folder, data)
    np.testing.assert_allclose(a.f, b.f, rtol=1e-6)


# ---------------------------------------------------------------- the real logs


@needs_rflymad
@pytest.mark.parametrize("path", RFLYMAD_LOGS, ids=lambda p: p.stem)
def test_rflymad_log_replays_with_px4_quadx(path):
    """Every RflyMAD log (per-output PWM_MAIN_MIN<n>/MAX<n> = -1) is read with the packaged
    px4-quadx config, which used to refuse it ("max -1.0 must exceed min -1.0"); the limits
    come from the global PWM_MAIN_MIN/MAX (1075/1950). The replay itself may still judge that
    px4-quadx's thrust curve does not carry this heavier vehicle, but not refuse the PWM."""
    config = load_config(packaged_config("px4-quadx"))
    flight = flightlog.read_flight_log(path, config.log, config.airframe.f_max)
    thrust = flight.thrust_info
    assert thrust["pwm_source"] == ["log parameters PWM_MAIN_MIN, PWM_MAIN_MAX"]
    assert thrust["pwm_min"] == [1075.0] * 4 and thrust["pwm_max"] == [1950.0] * 4
    assert flight.identity["ver_sw_release"] == "v1.12.3 (dev)"
    assert len(flight.time) > 1000 and np.all(np.isfinite(flight.f))
    try:
        run = replay.replay(path, config)
    except ConfigError as exc:
        assert "PWM" not in str(exc)
        # a 10 m flight read as on the ground throughout: the message says why, the thrust
        # the config's curve gives as a share of its weight
        x, af = flight.x, config.airframe
        share = np.median(np.cos(x[:, 0]) * np.cos(x[:, 1]) * flight.f.sum(axis=1))
        share /= af.mass * af.gravity
        assert share < 0.5 and f"thrust is {100 * share:.0f} % of the weight" in str(exc)
        assert f"height spans {np.ptp(x[:, 3]):.1f} m" in str(exc)
    else:
        assert np.all(np.isfinite(run.arrays[fmt.P]))


@pytest.fixture(scope="module")
def rflymad_flights():
    config = load_config(packaged_config("rflymad-hil"))
    flights = {
        int(p.stem.split("_")[1]): flightlog.read_flight_log(p, config.log, config.airframe.f_max)
        for p in RFLYMAD_LOGS
    }
    return config, flights


def hover_rows(flight, case: int) -> np.ndarray:
    """The steady hover before the fault: 3 s to 0.5 s before it, |v_h| < 0.2 m/s, h > 8 m."""
    t = flight.time
    fault = RFLYMAD_FAULT[case]
    rows = (t > fault - 3.0) & (t < fault - 0.5)
    return rows & (np.abs(flight.x[:, 7]) < 0.2) & (flight.x[:, 3] > 8.0)


@needs_rflymad
def test_rflymad_hover_thrust_carries_the_weight(rflymad_flights):
    """The README's hover check from the config's numbers: m g / 4 on the rotor_speed curve is
    s = 0.2646 (PWM 1264.6), the logs hover at 1264-1265 us, and 4 rotors' thrust at the logged
    hover PWM equals the weight within 1 %."""
    config, flights = rflymad_flights
    af, curve = config.airframe, config.log.thrust.parameters
    s_hover = (np.sqrt(af.mass * af.gravity / 4 / curve["c_t"]) - curve["b"]) / curve["a"]
    assert s_hover == pytest.approx(0.2646, abs=2e-4)
    assert len(flights) == 7
    for case, flight in flights.items():
        rows = hover_rows(flight, case)
        assert rows.sum() > 200, case
        pwm = np.median(flight.command[rows])
        assert 1263.0 <= pwm <= 1266.0, (case, pwm)
        thrust = flight.f[rows].sum(axis=1).mean()
        assert thrust == pytest.approx(af.mass * af.gravity, rel=0.01), case


@needs_rflymad
def test_rflymad_battery_estimates_and_setpoints(rflymad_flights):
    """What the logs hold: battery a constant 16.0 V; PX4's hover-thrust estimate about 0.21
    (its normalised thrust at hover) once valid; the accelerometer's mean z in hover about -g
    (m/s^2, FRD); the attitude and rate set-points tracked within 0.03 rad and 0.1 rad/s in
    hover; no altitude set-point (z NaN: the climb is velocity-controlled), v_h set-points."""
    config, flights = rflymad_flights
    g = config.airframe.gravity
    for case, flight in flights.items():
        rows = hover_rows(flight, case)
        assert np.all(flight.voltage == 16.0), case
        assert flight.thrust_info["voltage_applied"] is False
        assert 0.19 < np.nanmean(flight.hover_thrust[rows]) < 0.23, case
        assert np.mean(flight.specific_force[rows, 2]) == pytest.approx(-g, rel=0.02), case
        ref, x = flight.reference[rows], flight.x[rows]
        assert np.abs(ref[:, :3] - x[:, :3]).max() < 0.03, case
        assert np.abs(ref[:, 4:7] - x[:, 4:7]).mean() < 0.1, case
        assert np.isnan(flight.reference[:, 3]).all()
        assert np.isfinite(flight.reference[:, 7]).mean() > 0.9


@needs_shared
def test_shared_folder_thrust_is_unchanged_without_the_new_keys():
    """The shared ulog2csv folder (battery_status: a constant 16 V; no set-points, no
    sensor_combined): f is the rotor_speed curve of the logged PWM, exactly as before these keys
    existed, and stays bit-identical with stop_below 0 or voltage 16 given."""
    config = load_config(packaged_config("px4-quadx"))
    raw = flightlog.read_raw(SHARED_LOG)
    flight = flightlog.align(raw, config.log, config.airframe.f_max)
    expected = hand_rotor_speed(flight.command, 1.105e-5, 1148.0, -141.4)
    np.testing.assert_array_equal(flight.f, expected)
    assert np.all(flight.voltage == 16.0)
    assert flight.thrust_info["pwm_source"] == ["config"]
    assert np.isnan(flight.reference).all() and np.isnan(flight.hover_thrust).all()
    assert np.isnan(flight.specific_force).all()
    for extra in ({"stop_below": 0.0}, {"voltage": 16.0}):
        settings = replace(config.log, thrust=replace(config.log.thrust, **extra))
        again = flightlog.align(raw, settings, config.airframe.f_max)
        np.testing.assert_array_equal(again.f, flight.f)
        np.testing.assert_array_equal(again.x, flight.x)
    assert again.thrust_info["voltage_applied"] is True


def test_log_date_from_gps_time():
    """The log's UTC start: the first GPS sample with a fix (time_utc_usec > 0), less the boot
    time since the log started; no fix, no date."""
    from quadcap.flightlog import GPS, utc_start

    start_us = 5_000_000  # the log starts 5 s after boot
    topics = {
        (GPS, 0): {
            "timestamp": np.array([6e6, 8e6, 9e6]),  # no fix at 6 s, then 2024-07-26 11:53:40
            "time_utc_usec": np.array([0.0, 1_721_994_820e6, 1_721_994_821e6]),
        }
    }
    assert utc_start(start_us, topics) == "2024-07-26T11:53:37"  # 3 s before the fix
    topics[(GPS, 0)]["time_utc_usec"][:] = 0
    assert utc_start(start_us, topics) is None
    assert utc_start(start_us, {}) is None
