"""Simulated flights as PX4 flight logs (ULog, the simulate command's flight log output).

A simulated run (1 kHz truth) is sampled the way PX4 logs a flight and written as a ULog
version 1 file, from the format's specification
(https://docs.px4.io/main/en/dev_log/ulog_file_format.html); pyulog (`ulog_info`, `ulog2csv`)
and `quadcap replay` read it back. PX4's frames: the attitude quaternion (w, x, y, z) rotates
body FRD into NED; local position is NED (z = -h, vz = -v_h). Each topic has its own rate and
timestamp jitter and the small noise of what PX4's estimator would log; motor commands are PWM
(`actuator_outputs`) through the inverse of the config's rotor_speed thrust curve (rounded to
whole microseconds) or normalised `actuator_motors` through the inverse THR_MDL_FAC model, in
the config's motor order (`log.motors`). Each scheduled fault is a logged message at its onset.

Topics and rates (Hz): vehicle_attitude 100, vehicle_angular_velocity 250,
vehicle_local_position 50, actuator_outputs or actuator_motors 100, vehicle_land_detected 1.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcap.schema import ConfigError, package_version

BOOT_OFFSET = 20.0  # s of the log clock at simulation time 0 (take-off)
PWM_DISARMED = 900.0


@dataclass
class LogPlan:
    """What the synthetic log holds; rates in Hz."""

    rates: dict[str, float] = field(
        default_factory=lambda: {
            "vehicle_attitude": 100.0,
            "vehicle_angular_velocity": 250.0,
            "vehicle_local_position": 50.0,
            "commands": 100.0,
            "vehicle_land_detected": 1.0,
        }
    )
    jitter: float = 0.2  # timestamp jitter, fraction of each topic's period (uniform +-)
    noise: dict[str, float] = field(
        default_factory=lambda: {"angle": 0.002, "rate": 0.01, "h": 0.02, "v_h": 0.02}
    )  # standard deviations (rad, rad/s, m, m/s) of what PX4's estimator would log
    commands: str = "actuator_outputs"  # or actuator_motors
    pwm: tuple[float, float] = (1000.0, 2000.0)
    rotor_speed: tuple[float, float, float] = (1.105e-5, 1148.0, -141.4)  # c_t, a, b
    fac: float = 0.3  # THR_MDL_FAC (actuator_motors)
    f_max: float | np.ndarray = 6.125  # N, thr_mdl_fac scale (one, or per motor output)
    ground: float = 0.0  # s of disarmed ground time before take-off (PWM 900, landed)
    rate_topic: str = "vehicle_angular_velocity"  # or sensor_combined
    second_instance: bool = False  # also log instance 1 of the rate topic (a second IMU, wrong)
    yaw_reset: tuple[float, float] | None = None  # (sim time, yaw jump rad) of an EKF2 reset
    parameters: bool = True  # log PWM_MAIN_MIN/MAX and THR_MDL_FAC
    seed: int = 0
    motors: tuple[int, ...] | None = None  # the rotor of each motor output (None: 1, 2, ...)
    # m x 4 thrust, roll, pitch, yaw factors of PX4's mixer for the motor outputs
    # (quadcap.mixer.px4_factors): log the demands it allocates to the logged outputs
    # (actuator_controls_0 beside actuator_outputs, set-points beside actuator_motors)
    allocation: np.ndarray | None = None


def quaternion_from_euler(angles: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of ZYX Euler angles, body FRD to NED."""
    phi, theta, psi = (angles[:, i] / 2 for i in range(3))
    cf, sf, ct, st, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(theta),
        np.sin(theta),
        np.cos(psi),
        np.sin(psi),
    )
    return np.column_stack(
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ]
    )


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.column_stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _stamps(
    rng: np.random.Generator, t0: float, t1: float, rate: float, jitter: float
) -> np.ndarray:
    period = 1.0 / rate
    t = np.arange(t0, t1, period)
    t = t + rng.uniform(-jitter, jitter, len(t)) * period
    return np.sort(t[(t >= t0) & (t <= t1)])


def pwm_from_thrust(f: np.ndarray, plan: LogPlan) -> np.ndarray:
    c_t, a, b = plan.rotor_speed
    s = (np.sqrt(np.maximum(f, 0.0) / c_t) - b) / a
    lo, hi = plan.pwm
    return np.round(lo + np.clip(s, 0.0, 1.0) * (hi - lo))


def normalised_from_thrust(f: np.ndarray, plan: LogPlan) -> np.ndarray:
    fac, r = plan.fac, np.clip(f / plan.f_max, 0.0, 1.0)
    return (-(1 - fac) + np.sqrt((1 - fac) ** 2 + 4 * fac * r)) / (2 * fac)


# ---------------------------------------------------------------- topics from a simulated run


Topic = tuple[list[tuple[str, str]], dict[str, np.ndarray]]  # (fields (type, name)), columns


def topics_from_run(run: Any, plan: LogPlan) -> dict[tuple[str, int], Topic]:
    """The logged topics of a `quadcap.scenario.simulate` run held in memory."""
    r = run.result
    return topics_from_flight(np.asarray(r.time), np.asarray(r.x), np.asarray(r.f_c), plan)


def topics_from_flight(
    t_sim: np.ndarray, x: np.ndarray, f_c: np.ndarray, plan: LogPlan
) -> dict[tuple[str, int], Topic]:
    """The logged topics of a simulated flight: true state x and rotor thrust commands f_c
    (N, rotor order) at times t_sim; row i is at BOOT_OFFSET + t_sim[i] s of the log clock."""
    rng = np.random.default_rng(plan.seed)
    t_end = t_sim[-1]
    noise = plan.noise
    ground = plan.ground
    topics: dict[tuple[str, int], Topic] = {}

    def sample(rate: float, t0: float = -ground) -> tuple[np.ndarray, np.ndarray]:
        t = _stamps(rng, t0, t_end, rate, plan.jitter)
        # Truth at the stamp (ground time: the first state, at rest).
        xi = np.column_stack([np.interp(t, t_sim, x[:, j]) for j in range(8)])
        xi[t < 0, 4:] = 0.0
        return t, xi

    def us(t: np.ndarray) -> np.ndarray:
        return np.round((t + BOOT_OFFSET + ground) * 1e6).astype(np.uint64)

    # vehicle_attitude
    t, xi = sample(plan.rates["vehicle_attitude"])
    angles = xi[:, :3] + rng.normal(0, noise["angle"], (len(t), 3))
    q = quaternion_from_euler(angles)
    counter = np.zeros(len(t), dtype=np.uint8)
    delta = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    if plan.yaw_reset is not None:
        at, jump = plan.yaw_reset
        after = t >= at
        d = quaternion_from_euler(np.array([[0.0, 0.0, jump]]))
        q[after] = quaternion_product(np.repeat(d, after.sum(), 0), q[after])
        counter[after] = 1
        delta[after] = d
    q *= np.where(rng.random(len(t)) < 0.5, -1.0, 1.0)[:, None]  # q and -q: the same rotation
    sample_us = us(t)
    stamp = sample_us + rng.integers(100, 600, len(t)).astype(np.uint64)
    topics[("vehicle_attitude", 0)] = (
        [
            ("uint64_t", "timestamp"),
            ("uint64_t", "timestamp_sample"),
            ("float[4]", "q"),
            ("float[4]", "delta_q_reset"),
            ("uint8_t", "quat_reset_counter"),
        ],
        {
            "timestamp": stamp,
            "timestamp_sample": sample_us,
            "q": q,
            "delta_q_reset": delta,
            "quat_reset_counter": counter,
        },
    )

    # body rates
    t, xi = sample(plan.rates["vehicle_angular_velocity"])
    rates = xi[:, 4:7] + rng.normal(0, noise["rate"], (len(t), 3))
    sample_us = us(t)
    if plan.rate_topic == "vehicle_angular_velocity":
        fields = [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz")]
        columns = {"timestamp": sample_us + 300, "timestamp_sample": sample_us, "xyz": rates}
    else:
        fields = [
            ("uint64_t", "timestamp"),
            ("float[3]", "gyro_rad"),
            ("float[3]", "accelerometer_m_s2"),
        ]
        columns = {
            "timestamp": sample_us,
            "gyro_rad": rates,
            "accelerometer_m_s2": np.zeros((len(t), 3)),
        }
    topics[(plan.rate_topic, 0)] = (fields, columns)
    if plan.second_instance:  # a second sensor reading something else entirely
        wrong = {k: (v if k.startswith("timestamp") else v + 0.5) for k, v in columns.items()}
        topics[(plan.rate_topic, 1)] = (fields, wrong)

    # vehicle_local_position
    t, xi = sample(plan.rates["vehicle_local_position"])
    z = -(xi[:, 3] + rng.normal(0, noise["h"], len(t)))
    vz = -(xi[:, 7] + rng.normal(0, noise["v_h"], len(t)))
    sample_us = us(t)
    topics[("vehicle_local_position", 0)] = (
        [
            ("uint64_t", "timestamp"),
            ("uint64_t", "timestamp_sample"),
            ("float", "x"),
            ("float", "y"),
            ("float", "z"),
            ("float", "vx"),
            ("float", "vy"),
            ("float", "vz"),
        ],
        {
            "timestamp": sample_us + 400,
            "timestamp_sample": sample_us,
            "x": np.zeros(len(t)),
            "y": np.zeros(len(t)),
            "z": z,
            "vx": np.zeros(len(t)),
            "vy": np.zeros(len(t)),
            "vz": vz,
        },
    )

    # motor commands: the command in force at the stamp (the loop holds f_c over each 1 ms step)
    t = _stamps(rng, -ground, t_end, plan.rates["commands"], plan.jitter)
    idx = np.clip(np.searchsorted(t_sim, t, side="right") - 1, 0, len(t_sim) - 1)
    f = f_c[idx]
    if plan.motors is not None:  # output j drives rotor motors[j] (log.motors)
        f = f[:, [rotor - 1 for rotor in plan.motors]]
    m = f.shape[1]
    if plan.commands == "actuator_outputs":
        out = np.full((len(t), 16), 0.0)
        out[:, :m] = pwm_from_thrust(f, plan)
        out[t < 0, :m] = PWM_DISARMED
        out[:, m:12] = PWM_DISARMED  # configured but unused outputs sit at the disarmed value
        topics[("actuator_outputs", 0)] = (
            [("uint64_t", "timestamp"), ("uint32_t", "noutputs"), ("float[16]", "output")],
            {"timestamp": us(t), "noutputs": np.full(len(t), 12, dtype=np.uint32), "output": out},
        )
    else:
        out = np.full((len(t), 12), np.nan)
        out[:, :m] = normalised_from_thrust(f, plan)
        out[t < 0, :m] = np.nan  # disarmed
        topics[("actuator_motors", 0)] = (
            [
                ("uint64_t", "timestamp"),
                ("uint64_t", "timestamp_sample"),
                ("uint16_t", "reversible_flags"),
                ("float[12]", "control"),
            ],
            {
                "timestamp": us(t),
                "timestamp_sample": us(t),
                "reversible_flags": np.zeros(len(t), dtype=np.uint16),
                "control": out,
            },
        )

    if plan.allocation is not None:
        topics.update(_demands(plan, plan.allocation, t, out[:, :m], us(t)))

    # vehicle_land_detected: landed on the ground, airborne from take-off (sim time 0)
    t = np.arange(-ground, t_end, 1.0 / plan.rates["vehicle_land_detected"])
    landed = (t < 0).astype(np.uint8)
    topics[("vehicle_land_detected", 0)] = (
        [
            ("uint64_t", "timestamp"),
            ("bool", "ground_contact"),
            ("bool", "maybe_landed"),
            ("bool", "landed"),
        ],
        {"timestamp": us(t), "ground_contact": landed, "maybe_landed": landed, "landed": landed},
    )
    return topics


def _demands(
    plan: LogPlan, allocation: np.ndarray, t: np.ndarray, out: np.ndarray, stamp: np.ndarray
) -> dict[tuple[str, int], Topic]:
    """The rate controller's demands that PX4's mixer (`allocation`) allocates to the
    logged outputs `out` at times t: each output's thrust share (PWM through THR_MDL_FAC's
    model, or the normalised actuator_motors itself) through the allocation's inverse (least
    squares beyond four motors), logged 50 us before the outputs they gave (the same loop)."""
    if plan.commands == "actuator_outputs":
        lo, hi = plan.pwm
        u = np.clip((out - lo) / (hi - lo), 0.0, 1.0)
        share = (1.0 - plan.fac) * u + plan.fac * u**2
    else:
        share = np.nan_to_num(out)
    demands = np.linalg.lstsq(allocation, share.T, rcond=None)[0].T  # thrust, r, p, y
    demands[t < 0] = 0.0
    stamp = stamp - 50
    if plan.commands == "actuator_outputs":
        control = np.zeros((len(t), 8))
        control[:, [3, 0, 1, 2]] = demands
        return {
            ("actuator_controls_0", 0): (
                [
                    ("uint64_t", "timestamp"),
                    ("uint64_t", "timestamp_sample"),
                    ("float[8]", "control"),
                ],
                {"timestamp": stamp, "timestamp_sample": stamp, "control": control},
            )
        }
    fields = [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz")]
    thrust = np.zeros((len(t), 3))
    thrust[:, 2] = -demands[:, 0]
    return {
        ("vehicle_torque_setpoint", 0): (
            fields,
            {"timestamp": stamp, "timestamp_sample": stamp, "xyz": demands[:, 1:]},
        ),
        ("vehicle_thrust_setpoint", 0): (
            fields,
            {"timestamp": stamp, "timestamp_sample": stamp, "xyz": thrust},
        ),
    }


# ---------------------------------------------------------------- the ULog format


_TYPES = {
    "uint64_t": "<u8",
    "int64_t": "<i8",
    "uint32_t": "<u4",
    "int32_t": "<i4",
    "uint16_t": "<u2",
    "int16_t": "<i2",
    "uint8_t": "u1",
    "int8_t": "i1",
    "bool": "u1",
    "float": "<f4",
    "double": "<f8",
    "char": "S1",
}


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _dtype(fields: list[tuple[str, str]]) -> np.dtype:
    items = []
    for type_name, name in fields:
        base, _, count = type_name.partition("[")
        shape = (int(count[:-1]),) if count else ()
        items.append((name, _TYPES[base], shape))
    return np.dtype(items)  # packed: ULog has no implicit padding


def write_ulog(
    path: Path,
    topics: dict[tuple[str, int], Topic],
    parameters: dict[str, float | int] | None = None,
    info: dict[str, str] | None = None,
    messages: list[tuple[int, int, str]] | None = None,
) -> Path:
    """A ULog (version 1) file: header, flag bits, info, formats, parameters, subscriptions,
    then every topic's data messages and the logged `messages` ((timestamp us, level 0-7 as
    in syslog, text)) in time order."""
    out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0))
    out += _message(b"B", bytes(16) + bytes(24))
    for key, text in (info or {}).items():
        k = f"char[{len(text.encode())}] {key}".encode()
        out += _message(b"I", bytes([len(k)]) + k + text.encode())
    formats = {}
    for (name, _), (fields, _) in topics.items():
        formats[name] = fields
    for name, fields in formats.items():
        text = f"{name}:" + "".join(f"{t} {n};" for t, n in fields)
        out += _message(b"F", text.encode())
    for key, value in (parameters or {}).items():
        if isinstance(value, int):
            k, v = f"int32_t {key}".encode(), struct.pack("<i", value)
        else:
            k, v = f"float {key}".encode(), struct.pack("<f", value)
        out += _message(b"P", bytes([len(k)]) + k + v)
    rows: list[tuple[int, int, bytes]] = []
    for msg_id, ((name, instance), (fields, columns)) in enumerate(topics.items()):
        out += _message(b"A", struct.pack("<BH", instance, msg_id) + name.encode())
        dtype = _dtype(fields)
        n = len(columns["timestamp"])
        table = np.zeros(n, dtype=dtype)
        for _, field_name in fields:
            table[field_name] = columns[field_name]
        head = struct.pack("<H", msg_id)
        blob = table.tobytes()
        size = dtype.itemsize
        for i in range(n):
            payload = head + blob[i * size : (i + 1) * size]
            rows.append((int(columns["timestamp"][i]), msg_id, _message(b"D", payload)))
    for stamp, level, text in messages or []:
        payload = struct.pack("<BQ", ord("0") + level, stamp) + text.encode()
        rows.append((stamp, -1, _message(b"L", payload)))
    rows.sort(key=lambda r: (r[0], r[1]))
    out += b"".join(r[2] for r in rows)
    Path(path).write_bytes(bytes(out))
    return Path(path)


# ---------------------------------------------------------------- a simulated flight


SUFFIX = ".ulg"
WARNING = 4  # syslog level of the fault messages


def plan_for(config: Any, seed: int) -> LogPlan:
    """How a flight of `config` is logged so that a replay with that config reads it as the
    config's `log` section says: its motor order, its thrust model (rotor_speed: PWM in
    actuator_outputs between log.pwm's limits; thr_mdl_fac: normalised actuator_motors) and
    the logged values' noise drawn from `seed`."""
    log, af = config.log, config.airframe
    thrust = log.thrust
    p = thrust.parameters
    f_max = af.f_max[[r - 1 for r in log.motors]] if p.get("f_max") is None else p["f_max"]
    if thrust.model == "rotor_speed":
        return LogPlan(
            commands="actuator_outputs",
            pwm=(log.pwm_min, log.pwm_max),
            rotor_speed=(p["c_t"], p["a"], p["b"]),
            seed=seed,
            motors=tuple(log.motors),
        )
    if thrust.model != "thr_mdl_fac":  # the two encodings PX4 logs, each with its inverse here
        raise ConfigError(
            f"log.thrust.model: a simulated flight log is written for thr_mdl_fac or rotor_speed "
            f"commands, got {thrust.model}"
        )
    return LogPlan(
        commands="actuator_motors",
        fac=0.3 if p.get("fac") is None else p["fac"],
        f_max=np.asarray(f_max, dtype=float),
        seed=seed,
        motors=tuple(log.motors),
    )


def fault_messages(config: Any) -> list[tuple[float, str]]:
    """(time s, text) of each scheduled fault at its onset: the fault record of the log."""
    out = []
    for fault in config.faults:
        if fault.onset is None:
            continue
        output = list(config.log.motors).index(fault.rotor)
        lowest = min(fault.health)
        out.append(
            (
                float(fault.onset),
                f"quadcap simulated fault: rotor {fault.rotor} (motor output {output + 1}) "
                f"health falls from 1 at {fault.onset:.3f} s, lowest {lowest:.3f}",
            )
        )
    return out


def check_path(path: str | Path, option: str = "path") -> None:
    """ConfigError naming `option` unless `path` ends in .ulg."""
    if Path(path).suffix.lower() != SUFFIX:
        raise ConfigError(
            f"{option}: {Path(path).name} is not a ULog file name (expected {SUFFIX})"
        )


def write_flight(
    path: str | Path, time: np.ndarray, x: np.ndarray, f_c: np.ndarray, config: Any, seed: int
) -> Path:
    """Writes a simulated flight of `config` (true states x and thrust commands f_c at `time`)
    as a ULog file; the logged values' noise and jitter come from `seed`."""
    plan = plan_for(config, seed)
    topics = topics_from_flight(time, x, f_c, plan)
    parameters: dict[str, float | int] = {
        "PWM_MAIN_MIN": int(plan.pwm[0]),
        "PWM_MAIN_MAX": int(plan.pwm[1]),
        "THR_MDL_FAC": float(plan.fac),
    }
    info = {
        "sys_name": "PX4",
        "ver_hw": "QUADCAP_SIMULATION",
        "ver_sw": f"quadcap {package_version()}",
        "sys_toolchain": f"quadcap simulate, seed {seed}",
    }
    messages = [
        (int(round((t + BOOT_OFFSET) * 1e6)), WARNING, text) for t, text in fault_messages(config)
    ]
    return write_ulog(Path(path), topics, parameters, info, messages)
