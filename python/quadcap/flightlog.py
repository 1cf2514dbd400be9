"""PX4 flight logs: a ULog file (`.ulg`, read with pyulog) or a folder of its `ulog2csv` export
(`<name>_<topic>_<instance>.csv`) -> measured states and rotor thrust commands on one clock.

Frames (PX4): `vehicle_attitude.q` = (w, x, y, z) rotates body FRD into NED; quadcap's body
frame is FRD too, its Euler angles are the ZYX angles of that rotation and h is up, so
h = -z and v_h = -vz of `vehicle_local_position`.

One clock, nothing invented: the clock ticks at the median period of
the body-rate topic (the fastest state topic PX4 logs) from the latest first sample to the
earliest last sample of the topics used, inside the flight window. States are interpolated
linearly (yaw unwrapped first, so a pass through +-pi is no jump; EKF2's heading resets are
taken out with the logged reset deltas); motor commands are held from one logged sample to the
next (zero-order hold), as the motors held them; nothing is extrapolated past either end.

Beside the states, what the log holds for the assessment's reference and diagnosis, NaN on the
clock where the log has none: the controller's set-points in the state order (held, as PX4's
controllers hold them), the hover-thrust estimate (held), the battery voltage (held) and the
accelerometer's specific force (interpolated, a measurement like the states).
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from pyulog import ULog

from quadcap.config import COMMAND_TOPICS, RATE_TOPICS, LogSettings, ThrustModel
from quadcap.schema import ConfigError, describe, memory_limit
from quadcap.variants import THRUST_MODELS

ATTITUDE = "vehicle_attitude"
POSITION = "vehicle_local_position"
LAND = "vehicle_land_detected"
ATTITUDE_SETPOINT = "vehicle_attitude_setpoint"
RATES_SETPOINT = "vehicle_rates_setpoint"
POSITION_SETPOINT = "vehicle_local_position_setpoint"
HOVER_THRUST = "hover_thrust_estimate"
BATTERY = "battery_status"
STATUS = "vehicle_status"  # nav_state (flight mode), arming_state
MOTOR_LIMITS = "multirotor_motor_limits"  # saturation_status bits
GPS = "vehicle_gps_position"  # time_utc_usec: the log's date
# The rate controller's demands, for the output check (quadcap.mixer): normalised roll, pitch,
# yaw and thrust (PX4 <= 1.13), or torque and thrust set-points (PX4 >= 1.14).
DEMAND_TOPICS = ("actuator_controls_0", "vehicle_torque_setpoint", "vehicle_thrust_setpoint")
ACCELEROMETER = "sensor_combined"  # accelerometer_m_s2, body FRD (also a rate topic)
# Optional topics: without them the matching FlightLog arrays are NaN.
EXTRA_TOPICS = (
    ATTITUDE_SETPOINT,
    RATES_SETPOINT,
    POSITION_SETPOINT,
    HOVER_THRUST,
    BATTERY,
    STATUS,
    MOTOR_LIMITS,
    GPS,
    *DEMAND_TOPICS,
)
TOPICS = (ATTITUDE, POSITION, LAND, *RATE_TOPICS, *COMMAND_TOPICS, *EXTRA_TOPICS)
RATE_FIELDS = {"vehicle_angular_velocity": "xyz", "sensor_combined": "gyro_rad"}
COMMAND_FIELDS = {"actuator_motors": "control", "actuator_outputs": "output"}
# A motor output counts as driven when it takes more than this many distinct values in the
# flight window: the attitude controller modulates a motor's command continually, while unused
# and servo outputs sit at their disarmed, trim or failsafe values (900, 1500, 0 ...).
DRIVEN_VALUES = 10
# PWM limit parameters, per bound the first one set wins: per output (PX4 1.12+; -1 there means
# unset, use the global value), then the older global ones, then ArduCopter's (0 there means
# the throttle channel's range, RC3); none set: the config's log.pwm.
PWM_PARAMETERS = (
    ("PWM_MAIN_MIN{n}", "PWM_MAIN_MAX{n}"),
    ("PWM_MAIN_MIN", "PWM_MAIN_MAX"),
    ("PWM_MIN", "PWM_MAX"),
    ("MOT_PWM_MIN", "MOT_PWM_MAX"),
    ("RC3_MIN", "RC3_MAX"),
)
UNSET_PWM = (-1.0, 0.0)  # PX4's and ArduCopter's "not set here" values of a PWM parameter
RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF  # sensor_combined: no accelerometer sample in this row
_CSV_NAME = re.compile(
    r"^(?P<log>.+?)_(?P<topic>" + "|".join(TOPICS) + r")_(?P<instance>\d+)\.csv$"
)
_DATE = re.compile(r"(\d{4})[-_](\d{1,2})[-_](\d{1,2})[-_T](\d{1,2})[-_:](\d{1,2})[-_:](\d{1,2})")


@dataclass
class RawLog:
    """The topics of one log as column arrays, by (topic, instance); parameters and identity."""

    path: Path
    topics: dict[tuple[str, int], dict[str, np.ndarray]]
    parameters: dict[str, float]
    identity: dict[str, Any]
    # the autopilot's own messages in time order: {time (s of the log clock), source, text}
    messages: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class FlightLog:
    """A log on one uniform clock (row i at time[i], s of the log clock, i.e. since boot)."""

    time: np.ndarray  # N
    dt: float  # s
    x: np.ndarray  # N x 8, phi, theta, psi (unwrapped), h, p, q, r, v_h
    f: np.ndarray  # N x m rotor thrust commands, N (airframe order)
    command: np.ndarray  # N x m the logged commands they came from (PWM us or normalised)
    command_topic: str
    rate_topic: str
    window: tuple[float, float]  # the clock's span: flight window and topic overlap, s
    window_source: str  # "vehicle_land_detected", "arguments" or a mix
    identity: dict[str, Any]
    voltage: np.ndarray  # N battery voltage, V (NaN: not logged)
    reference: np.ndarray  # N x 8 set-points in the state order of x (NaN: none logged)
    hover_thrust: np.ndarray  # N PX4's hover-thrust estimate, normalised (NaN: none valid)
    specific_force: np.ndarray  # N x 3 accelerometer, m/s^2, body FRD (NaN: not logged)
    status: np.ndarray  # N x 2 vehicle_status nav_state, arming_state, held (NaN: not logged)
    saturation: np.ndarray  # N multirotor_motor_limits.saturation_status, held (NaN: not logged)
    thrust_info: dict[str, Any] = field(default_factory=dict)  # limits, fac and their sources
    messages: list[dict[str, Any]] = field(default_factory=list)  # RawLog.messages
    # N x m the thrust of the logged outputs where `f` differs from it (an output that left the
    # mixer: f is what the mixer asked of it, quadcap.mixer); None: f is that thrust
    delivered: np.ndarray | None = None


# ---------------------------------------------------------------- reading


def _quiet(call: Any, *args: Any, **kwargs: Any) -> Any:
    """pyulog prints warnings on stdout; keep the CLI's stdout for its own output."""
    with contextlib.redirect_stdout(io.StringIO()):
        return call(*args, **kwargs)


def _start_time(text: str) -> str | None:
    match = _DATE.search(text)
    if not match:
        return None
    try:
        year, month, day, hour, minute, second = (int(g) for g in match.groups())
        return datetime(year, month, day, hour, minute, second).isoformat()
    except ValueError:
        return None


def release_name(value: Any) -> str | None:
    """PX4's ver_sw_release (bytes major, minor, patch, type) as "v1.12.3", the type added
    unless it is a release (255): "(RC)" from 192, "(beta)" from 128, "(alpha)" from 64, else
    "(dev)", MAVLink's FIRMWARE_VERSION_TYPE ranges. pyulog's get_version_info_str gives None
    for a dev build (a commit after a tag, as in the RflyMAD logs); quadcap names it. None when
    the field is absent or 0."""
    if not isinstance(value, int) or isinstance(value, bool) or not 0 < value < 2**32:
        return None
    major, minor, patch, kind = ((value >> shift) & 0xFF for shift in (24, 16, 8, 0))
    tags = ((255, ""), (192, " (RC)"), (128, " (beta)"), (64, " (alpha)"), (0, " (dev)"))
    tag = next(t for floor, t in tags if kind >= floor)
    return f"v{major}.{minor}.{patch}{tag}"


def read_ulog(path: Path) -> RawLog:
    # pyulog opens a named file and leaves it open when it cannot parse it (a ResourceWarning):
    # it reads this handle, which is closed either way.
    try:
        with open(path, "rb") as handle:
            ulog = _quiet(ULog, handle, list(TOPICS), True)
    except Exception as exc:  # pyulog raises several types for files it cannot parse
        raise ConfigError(f"{path}: not a readable ULog file ({exc})") from None
    topics: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    for d in ulog.data_list:
        with np.errstate(invalid="ignore"):  # a damaged field's bits cast to NaN, checked later
            columns = {k: np.asarray(v, dtype=float) for k, v in d.data.items()}
        if len(columns.get("timestamp", ())) > 0:
            topics[(d.name, int(d.multi_id))] = columns
    info = ulog.msg_info_dict
    identity = {
        "file": str(path),
        "format": "ulog",
        "autopilot": "px4",
        "sys_name": info.get("sys_name"),
        "ver_sw": info.get("ver_sw"),
        "ver_sw_release": release_name(info.get("ver_sw_release")),
        "start_time": _start_time(path.name)
        or _start_time(str(path.parent))
        or utc_start(int(ulog.start_timestamp), topics),
        "start_timestamp_us": int(ulog.start_timestamp),
        "truncated": bool(ulog.file_corruption),
    }
    parameters: dict[str, float] = {}
    for name, value in ulog.initial_parameters.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):  # a damaged type field
            raise ConfigError(
                f"{path}: damaged ULog file: parameter {describe(name)} holds "
                f"{describe(value)}, not a number"
            )
        parameters[str(name)] = float(value)
    return RawLog(path, topics, parameters, identity)


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], bool]:
    """Columns of one ulog2csv file; a last line cut short (an export that stopped) is dropped."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc})") from None
    cut = not text.endswith("\n")
    lines = text.splitlines()
    if cut and len(lines) > 1:
        lines = lines[:-1]
    header = lines[0].split(",") if lines else []
    if not header or header[0] != "timestamp":
        raise ConfigError(f"{path}: not a ulog2csv file (first column must be timestamp)")
    if len(lines) < 2:  # a topic with no samples (NumPy would warn of the empty input)
        return {}, cut
    try:
        values = np.loadtxt(lines[1:], delimiter=",", ndmin=2, dtype=float)
    except ValueError as exc:
        raise ConfigError(f"{path}: not a ulog2csv file ({str(exc).splitlines()[0]})") from None
    if values.shape[0] and values.shape[1] != len(header):
        raise ConfigError(f"{path}: rows do not match the {len(header)} header columns")
    for j, name in enumerate(header):  # a clock of NaN would pass for an empty flight window
        if name in ("timestamp", "timestamp_sample") and not np.isfinite(values[:, j]).all():
            line = int(np.argmin(np.isfinite(values[:, j]))) + 2
            raise ConfigError(f"{path}: {name} is not a number on line {line}")
    return {name: values[:, j] for j, name in enumerate(header)} if values.size else {}, cut


def read_csv_folder(path: Path) -> RawLog:
    files = sorted(p for p in path.iterdir() if _CSV_NAME.match(p.name))
    inner = sorted(
        d.name
        for d in path.iterdir()
        if d.is_dir() and any(_CSV_NAME.match(q.name) for q in d.iterdir())
    )
    if not files and inner:
        shown = " ".join(str(path / d) for d in inner[:3]) + (" ..." if len(inner) > 3 else "")
        raise ConfigError(
            f"{path}: a folder of {len(inner)} ulog2csv folders, not one log's; pass each "
            f"folder as a log ({shown})"
        )
    if not files:
        raise ConfigError(
            f"{path}: no .ulg logs and no ulog2csv files (<name>_<topic>_<instance>.csv) of "
            f"the topics {', '.join(TOPICS[:3])} ... ({len(TOPICS)} topics)"
        )
    names = {_CSV_NAME.match(p.name).group("log") for p in files}  # type: ignore[union-attr]
    if len(names) > 1:
        raise ConfigError(f"{path}: CSV files of more than one log ({', '.join(sorted(names))})")
    topics: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    truncated = False
    for p in files:
        match = _CSV_NAME.match(p.name)
        assert match is not None
        columns, cut = _read_csv(p)
        truncated |= cut
        if len(columns.get("timestamp", ())) > 0:
            topics[(match.group("topic"), int(match.group("instance")))] = columns
    (name,) = names
    identity = {
        "file": str(path),
        "format": "ulog2csv",
        "autopilot": "px4",
        "log_name": name,
        "sys_name": None,
        "ver_sw": None,
        "ver_sw_release": None,
        "start_time": _start_time(name),
        "start_timestamp_us": None,
        "truncated": truncated,
    }
    return RawLog(path, topics, {}, identity)


DATAFLASH_SUFFIXES = (".bin", ".log")  # ArduPilot's binary and text DataFlash logs


def read_raw(path: str | Path) -> RawLog:
    """A `.ulg` file, a folder of one log's ulog2csv files, or an ArduPilot DataFlash log
    (`.bin`, `.log`)."""
    path = Path(path)
    if path.is_dir():
        return read_csv_folder(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such file or folder")
    if not path.is_file():  # a pipe would block the read, a device never end it
        raise ConfigError(f"{path}: not a regular file or folder, expected a .ulg log")
    if path.suffix.lower() in DATAFLASH_SUFFIXES:
        # pymavlink loads only for ArduPilot logs (its import costs about 0.2 s)
        from quadcap import dataflash

        return dataflash.read_dataflash(path)
    return read_ulog(path)


# ---------------------------------------------------------------- topics -> signals


def _topic(log: RawLog, name: str, alternatives: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Instance 0 of a topic (further instances, e.g. a second IMU, are not used)."""
    columns = log.topics.get((name, 0))
    if columns is None:
        others = f" (alternatives: {', '.join(alternatives)})" if alternatives else ""
        raise ConfigError(f"{log.path}: topic {name} missing{others}")
    return columns


def first_present(log: RawLog, choice: str, names: tuple[str, ...], what: str) -> str:
    if choice != "auto":
        _topic(log, choice, tuple(n for n in names if n != choice))
        return choice
    for name in names:
        if (name, 0) in log.topics:
            return name
    raise ConfigError(f"{log.path}: no {what} topic (needs one of {', '.join(names)})")


def _columns(log: RawLog, topic: str, columns: dict[str, np.ndarray], names: list[str]) -> Any:
    missing = [n for n in names if n not in columns]
    if missing:
        raise ConfigError(f"{log.path}: topic {topic} has no field {missing[0]}")
    return np.column_stack([columns[n] for n in names])


def _sample_time(columns: dict[str, np.ndarray]) -> np.ndarray:
    """Seconds of the log clock: when the data was sampled (timestamp_sample) when logged."""
    t = columns.get("timestamp_sample", columns["timestamp"])
    return np.asarray(t, dtype=float) * 1e-6


def _ordered(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples in time order, one per time stamp (the last one logged wins)."""
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    keep = np.append(np.diff(t) > 0, True)
    return t[keep], values[keep]


def euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) of unit quaternions (w, x, y, z), N x 4 -> N x 3."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([phi, theta, psi])


def attitude(log: RawLog) -> tuple[np.ndarray, np.ndarray]:
    """(t, N x 3 Euler angles) with yaw unwrapped and EKF2's heading resets taken out: when
    quat_reset_counter steps, the yaw of delta_q_reset (q_after = delta_q_reset q_before) is
    removed from every later yaw, so the heading stays continuous."""
    columns = _topic(log, ATTITUDE)
    q = _columns(log, ATTITUDE, columns, [f"q[{i}]" for i in range(4)])
    t, q = _ordered(_sample_time(columns), q)
    if not np.all(np.isfinite(q)) or np.any(np.linalg.norm(q, axis=1) < 0.5):
        raise ConfigError(f"{log.path}: topic {ATTITUDE} holds non-unit quaternions")
    angles = euler_from_quaternion(q)
    delta_names = [f"delta_q_reset[{i}]" for i in range(4)]
    if "quat_reset_counter" in columns and all(n in columns for n in delta_names):
        _, counter = _ordered(_sample_time(columns), columns["quat_reset_counter"])
        _, delta = _ordered(_sample_time(columns), _columns(log, ATTITUDE, columns, delta_names))
        steps = np.flatnonzero(np.diff(counter) != 0) + 1
        jump = np.zeros(len(t))
        if steps.size:
            jump[steps] = euler_from_quaternion(delta[steps])[:, 2]
        angles[:, 2] -= np.cumsum(jump)
    angles[:, 2] = np.unwrap(angles[:, 2])
    return t, angles


# rad/s: 4000 deg/s, the widest full scale of the gyros PX4 drives (most are set to 2000 deg/s)
RATE_FULL_SCALE = math.radians(4000.0)


def body_rates(log: RawLog, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, N x 3 body rates); a rate beyond any gyro's full scale (RATE_FULL_SCALE) cannot have
    been measured and is damage, refused naming the log, topic, field and time (a bit flip made
    one 7e33 rad/s, and the filter's estimate NaN)."""
    columns = log.topics[(topic, 0)]
    base = RATE_FIELDS[topic]
    names = [f"{base}[{i}]" for i in range(3)]
    t, rates = _ordered(_sample_time(columns), _columns(log, topic, columns, names))
    beyond = np.abs(rates) > RATE_FULL_SCALE  # NaN compares False: check_finite names it
    if beyond.any():
        row = int(np.argmax(beyond.any(axis=1)))
        column = int(np.argmax(beyond[row]))
        raise ConfigError(
            f"{log.path}: topic {topic} field {names[column]} is {rates[row, column]:.3g} rad/s "
            f"at {t[row]:.3f} s, beyond any gyro's full scale ({RATE_FULL_SCALE:.1f} rad/s, "
            f"4000 deg/s; {int(beyond.any(axis=1).sum())} of {len(t)} samples)"
        )
    return t, rates


def vertical(log: RawLog) -> tuple[np.ndarray, np.ndarray]:
    """(t, N x 2 [h, v_h]) from NED z and vz. A NaN sample is skipped (PX4 publishes NaN while
    its estimate is not valid, and the clock interpolates between valid ones); an infinite one
    is damage, refused naming the log, topic, field and time."""
    columns = _topic(log, POSITION)
    zv = _columns(log, POSITION, columns, ["z", "vz"])
    t, zv = _ordered(_sample_time(columns), zv)
    infinite = np.isinf(zv)
    if infinite.any():
        row = int(np.argmax(infinite.any(axis=1)))
        name = ("z", "vz")[int(np.argmax(infinite[row]))]
        raise ConfigError(
            f"{log.path}: topic {POSITION} field {name} is infinite at {t[row]:.3f} s "
            f"({int(infinite.any(axis=1).sum())} of {len(t)} samples; NaN, PX4's invalid "
            "estimate, is skipped)"
        )
    ok = np.all(np.isfinite(zv), axis=1)
    if not ok.any():
        raise ConfigError(f"{log.path}: topic {POSITION} has no sample with finite z and vz")
    return t[ok], -zv[ok]


def flight_window(log: RawLog) -> tuple[float, float]:
    """From the first airborne sample of vehicle_land_detected to the first grounded sample
    after the last airborne one (infinite if the log ends airborne); airborne means landed,
    maybe_landed and ground_contact all 0 (whichever of them the log has)."""
    columns = _topic(log, LAND)
    flags = [columns[n] for n in ("landed", "maybe_landed", "ground_contact") if n in columns]
    if not flags:
        raise ConfigError(f"{log.path}: topic {LAND} has no field landed")
    t = columns["timestamp"] * 1e-6
    order = np.argsort(t, kind="stable")
    t = t[order]
    airborne = ~np.any(np.column_stack(flags)[order] != 0, axis=1)
    idx = np.flatnonzero(airborne)
    if idx.size == 0:
        raise ConfigError(f"{log.path}: empty flight window ({LAND} never leaves the ground)")
    last = idx[-1]
    return float(t[idx[0]]), float(t[last + 1]) if last + 1 < len(t) else math.inf


# ---------------------------------------------------------------- optional topics


def _hold(time: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Zero-order hold on `time`: the last sample at or before each tick, NaN before the first."""
    idx = np.searchsorted(t, time, side="right") - 1
    out = np.array(values[np.maximum(idx, 0)], dtype=float)
    out[idx < 0] = np.nan
    return out


def _interpolated(time: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation on `time`, NaN outside the samples' span."""
    out = np.column_stack([np.interp(time, t, v) for v in values.T])
    out[(time < t[0]) | (time > t[-1])] = np.nan
    return out


def _optional(log: RawLog, topic: str, names: list[str]) -> tuple[np.ndarray, ...] | None:
    """(t, samples x fields) of an optional topic, or None when it or a field is not logged."""
    columns = log.topics.get((topic, 0))
    if columns is None or any(n not in columns for n in names):
        return None
    return _ordered(_sample_time(columns), np.column_stack([columns[n] for n in names]))


def attitude_setpoint(log: RawLog) -> tuple[np.ndarray, ...] | None:
    """(t, ZYX Euler angles) of vehicle_attitude_setpoint: q_d, or roll/pitch/yaw_body in logs
    before q_d; rows without a unit quaternion are NaN."""
    samples = _optional(log, ATTITUDE_SETPOINT, [f"q_d[{i}]" for i in range(4)])
    if samples is None:
        return _optional(log, ATTITUDE_SETPOINT, ["roll_body", "pitch_body", "yaw_body"])
    t, q = samples
    unit = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(np.nan_to_num(q), axis=1) > 0.5)
    angles = np.full((len(t), 3), np.nan)
    angles[unit] = euler_from_quaternion(q[unit])
    return t, angles


def setpoints(log: RawLog, time: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """N x 8 set-points in the state order on `time`, held; the yaw set-point on the 2 pi
    branch nearest the measured (unwrapped) yaw `psi`, h = -z and v_h = -vz."""
    ref = np.full((len(time), 8), np.nan)
    angles = attitude_setpoint(log)
    if angles is not None:
        ref[:, :3] = _hold(time, *angles)
        ref[:, 2] += 2 * np.pi * np.round((psi - ref[:, 2]) / (2 * np.pi))
    rates = _optional(log, RATES_SETPOINT, ["roll", "pitch", "yaw"])
    if rates is not None:
        ref[:, 4:7] = _hold(time, *rates)
    vertical_sp = _optional(log, POSITION_SETPOINT, ["z", "vz"])
    if vertical_sp is not None:
        ref[:, [3, 7]] = -_hold(time, *vertical_sp)
    return ref


def _held(log: RawLog, topic: str, names: list[str], time: np.ndarray) -> np.ndarray:
    """N x fields of an optional topic held on `time` (NaN before its first sample, or all NaN
    when it is not logged): the flight mode and arming state, the motors' saturation flags."""
    samples = _optional(log, topic, names)
    return np.full((len(time), len(names)), np.nan) if samples is None else _hold(time, *samples)


def utc_start(
    log_start_us: int, topics: dict[tuple[str, int], dict[str, np.ndarray]]
) -> str | None:
    """The UTC date and time of the log's start from GPS (vehicle_gps_position.time_utc_usec at
    its first sample with a fix, less the boot time since the log started), ISO 8601; None
    without one."""
    columns = topics.get((GPS, 0))
    if columns is None or "time_utc_usec" not in columns:
        return None
    utc, boot = columns["time_utc_usec"], columns["timestamp"]
    fixed = np.flatnonzero(utc > 0)
    if not fixed.size:
        return None
    start = (utc[fixed[0]] - (boot[fixed[0]] - log_start_us)) / 1e6
    try:
        when = datetime.fromtimestamp(start, tz=timezone.utc)
    except (ValueError, OverflowError, OSError):  # a damaged header or GPS clock: no date
        return None
    return when.replace(tzinfo=None).isoformat(timespec="seconds")


def hover_thrust(log: RawLog, time: np.ndarray) -> np.ndarray:
    """PX4's hover-thrust estimate (normalised thrust), held; NaN where it is not valid."""
    estimate = _optional(log, HOVER_THRUST, ["hover_thrust"])
    if estimate is None:
        return np.full(len(time), np.nan)
    t, value = estimate
    valid = _optional(log, HOVER_THRUST, ["valid"])
    if valid is not None:
        value = np.where(valid[1] != 0, value, np.nan)
    return _hold(time, t, value)[:, 0]


def battery_voltage(log: RawLog, time: np.ndarray) -> tuple[np.ndarray, str | None]:
    """(battery voltage on `time`, held; its field): voltage_filtered_v, else voltage_v;
    readings <= 0 (no battery measured) are NaN."""
    for name in ("voltage_filtered_v", "voltage_v"):
        reading = _optional(log, BATTERY, [name])
        if reading is not None:
            t, v = reading
            v = np.where(v > 0, v, np.nan)
            return _hold(time, t, v)[:, 0], f"{BATTERY}.{name}"
    return np.full(len(time), np.nan), None


def specific_force(log: RawLog, time: np.ndarray) -> np.ndarray:
    """N x 3 accelerometer_m_s2 of sensor_combined (body FRD, m/s^2), interpolated, at its own
    sample time (timestamp + accelerometer_timestamp_relative when logged and valid)."""
    columns = log.topics.get((ACCELEROMETER, 0))
    names = [f"accelerometer_m_s2[{i}]" for i in range(3)]
    if columns is None or any(n not in columns for n in names):
        return np.full((len(time), 3), np.nan)
    t = columns["timestamp"].astype(float)
    relative = columns.get("accelerometer_timestamp_relative")
    keep = np.ones(len(t), dtype=bool)
    if relative is not None:
        keep = relative != RELATIVE_TIMESTAMP_INVALID
        t = t + np.where(keep, relative, 0.0)
    t, f = _ordered(t[keep] * 1e-6, np.column_stack([columns[n] for n in names])[keep])
    if len(t) == 0:
        return np.full((len(time), 3), np.nan)
    return _interpolated(time, t, f)


# ---------------------------------------------------------------- thrust


def _pwm_parameter(log: RawLog, names: tuple[str, ...], output: int) -> str | None:
    """The first of `names` (formatted for 1-based output n) the log sets (UNSET_PWM: not)."""
    for name in names:
        key = name.format(n=output)
        if key in log.parameters and log.parameters[key] not in UNSET_PWM:
            return key
    return None


def pwm_limits(log: RawLog, settings: LogSettings, outputs: int) -> tuple[np.ndarray, ...]:
    """Per output (j = 0 ..) its PWM min and max, each bound from the first PWM_PARAMETERS
    entry set in the log, else from log.pwm; and the source of each output's pair."""
    lo = np.full(outputs, settings.pwm_min)
    hi = np.full(outputs, settings.pwm_max)
    source = ["config"] * outputs
    if settings.pwm_from_log:
        for j in range(outputs):
            a = _pwm_parameter(log, tuple(low for low, _ in PWM_PARAMETERS), j + 1)
            b = _pwm_parameter(log, tuple(high for _, high in PWM_PARAMETERS), j + 1)
            lo[j] = log.parameters[a] if a else lo[j]
            hi[j] = log.parameters[b] if b else hi[j]
            if a and b:
                source[j] = f"log parameters {a}, {b}"
            elif a or b:
                source[j] = f"log parameter {a or b}, config {'max' if a else 'min'}"
    bad = np.flatnonzero(~(hi > lo))
    if bad.size:
        j = int(bad[0])
        raise ConfigError(
            f"{log.path}: PWM limits of output[{j}] ({source[j]}): max {hi[j]} must exceed "
            f"min {lo[j]}"
        )
    return lo, hi, np.array(source, dtype=object)


def thrust(
    model: ThrustModel,
    s: np.ndarray,
    f_max: np.ndarray,
    parameters: Mapping[str, Any],
    ratio: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Thrust (N) at throttle s (rows: samples, columns: rotors with airframe f_max) by the
    model's curve with its resolved `parameters` (_thrust_parameters); `ratio` is V / V_ref of
    each row (1: uncompensated); 0 below the model's stop_below."""
    f = THRUST_MODELS[model.model].curve(parameters, s, f_max, ratio)
    return np.where(s < model.stop_below, 0.0, f)


def check_thrust_model(
    model: ThrustModel, f_max: np.ndarray, parameters: Mapping[str, Any], where: str
) -> None:
    """ConfigError when the model gives negative thrust anywhere on s in [0, 1]."""
    s = np.linspace(0.0, 1.0, 101)
    f = thrust(model, s[:, None], np.asarray(f_max)[None, :], parameters)
    worst = np.unravel_index(np.argmin(f), f.shape)
    if f[worst] < 0:
        raise ConfigError(
            f"{where}: the {model.model} thrust model gives negative thrust "
            f"({f[worst]:.4g} N at throttle {s[worst[0]]:.2f}); expected f >= 0 on [0, 1]"
        )


MIN_STEP = 1e-4  # s: no body-rate topic is logged faster than 10 kHz
HELD_ROWS, MIN_HELD = 2, 1000  # clock rows at most per body-rate sample (plus a few seconds)
MAX_CLOCK_ROWS = 20_000_000  # rows of one replay clock (5.5 h at 1 kHz)


def clock_bytes(rows: int, rotors: int) -> float:
    """Peak memory of replaying `rows` clock rows: the aligned log (about 22 + 2 m doubles a
    row), and each pass's core arrays (about 54 + 4 m) held twice while they are placed on the
    clock, for the causal pass and the smoothed one."""
    return 8.0 * rows * ((22 + 2 * rotors) + 4 * (54 + 4 * rotors))


def check_clock(
    log: RawLog, topic: str, dt: float, rows: int, rotors: int, times: dict[str, np.ndarray]
) -> None:
    """ConfigError, before anything is allocated, when the clock is absurd: a step below
    MIN_STEP (samples in bursts), or more rows than MAX_CLOCK_ROWS or half the memory allows
    (a jump of the timestamps); the message names the longest gap between samples."""
    if dt < MIN_STEP:
        raise ConfigError(
            f"{log.path}: topic {topic} has a median step of {dt * 1e6:.3g} us (samples in "
            f"bursts?); expected at least {MIN_STEP * 1e6:.0f} us"
        )
    need, memory = clock_bytes(rows, rotors), memory_limit()
    samples = len(times.get(topic, ()))
    # Most rows would hold no body-rate sample of their own: a gap of the timestamps that fits
    # in memory would still be assessed as a flight of held samples.
    held = rows > HELD_ROWS * samples + MIN_HELD
    if rows <= MAX_CLOCK_ROWS and need <= memory / 2 and not held:
        return
    gaps = {name: np.diff(t) for name, t in times.items() if len(t) > 1}
    name = max(gaps, key=lambda k: gaps[k].max())
    at = int(np.argmax(gaps[name]))
    gap = f"the longest gap: {gaps[name][at]:,.4g} s in {name} at {times[name][at]:,.3f} s"
    if rows <= MAX_CLOCK_ROWS and need <= memory / 2:
        raise ConfigError(
            f"{log.path}: the clock would have {rows:,} rows of {dt * 1e3:.3g} ms for "
            f"{samples:,} samples of {topic} (at most {HELD_ROWS} rows a sample); {gap} "
            "(use `start`/`end`)"
        )
    raise ConfigError(
        f"{log.path}: the clock would have {rows:,} rows of {dt * 1e3:.3g} ms (about "
        f"{need / 1e9:,.3g} GB; at most {MAX_CLOCK_ROWS:,} rows and half the memory, "
        f"{memory / 2e9:.3g} GB); {gap} (use `start`/`end`)"
    )


def check_finite(
    log: RawLog, time: np.ndarray, values: np.ndarray, sources: list[tuple[str, str]]
) -> None:
    """ConfigError naming the log, topic, field and time when a column of `values` (on the
    clock `time`) is not finite; `sources` gives each column's (topic, field)."""
    bad = ~np.isfinite(values)
    if not bad.any():
        return
    rows, columns = np.nonzero(bad)
    row, column = int(rows[0]), int(columns[np.argmin(rows)])
    topic, name = sources[column]
    count = int(bad[:, column].sum())
    raise ConfigError(
        f"{log.path}: topic {topic} field {name} is not finite at {time[row]:.3f} s "
        f"({count} of {len(time)} clock rows)"
    )


def align(log: RawLog, settings: LogSettings, f_max: np.ndarray) -> FlightLog:
    """States and thrust commands of a raw log on the clock of its body-rate topic, inside the
    flight window. `f_max` (N, airframe order) is the rotors' thrust at full throttle, for a
    thrust model that scales with it (thr_mdl_fac)."""
    m = len(f_max)  # settings.motors drives each of these once (config.parse_log)
    rate_topic = first_present(log, settings.rates, RATE_TOPICS, "body-rate")
    command_topic = first_present(log, settings.commands, COMMAND_TOPICS, "motor command")
    t_att, angles = attitude(log)
    t_rate, rates = body_rates(log, rate_topic)
    t_pos, vert = vertical(log)
    columns = log.topics[(command_topic, 0)]
    base = COMMAND_FIELDS[command_topic]
    available = sorted(
        int(k[len(base) + 1 : -1]) for k in columns if k.startswith(base + "[") and k[-1] == "]"
    )
    outputs = len(available)
    raw = _columns(log, command_topic, columns, [f"{base}[{j}]" for j in range(outputs)])
    t_cmd, raw = _ordered(columns["timestamp"] * 1e-6, raw)

    if len(t_rate) < 2:
        raise ConfigError(f"{log.path}: topic {rate_topic} has fewer than 2 samples")
    dt = float(np.median(np.diff(t_rate)))

    start, end = settings.start, settings.end  # start before end (replay.check_window)
    sources = ["arguments" if v is not None else LAND for v in (start, end)]
    if start is None or end is None:
        w0, w1 = flight_window(log)
        start = w0 if start is None else start
        end = w1 if end is None else end
    window_source = sources[0] if sources[0] == sources[1] else f"{sources[0]}, {sources[1]}"
    log_first = max(t_att[0], t_rate[0], t_pos[0], t_cmd[0])
    log_last = min(t_att[-1], t_rate[-1], t_pos[-1], t_cmd[-1])
    span = f"the topics of {log.path} overlap from {log_first:.3f} s to {log_last:.3f} s"
    if settings.start is not None and settings.start >= log_last:
        raise ConfigError(f"start: {settings.start:g} s is at or after the log's end ({span})")
    if settings.end is not None and settings.end <= log_first:
        raise ConfigError(f"end: {settings.end:g} s is at or before the log's start ({span})")
    first = max(start, log_first)
    last = min(end, log_last)
    if not last - first >= dt:
        raise ConfigError(
            f"{log.path}: empty flight window (from {start:.3f} s to {end:.3f} s the topics "
            f"overlap from {first:.3f} s to {last:.3f} s, less than one step of {dt:.4f} s)"
        )
    n = int(math.floor((last - first) / dt + 1e-9)) + 1
    topics = {ATTITUDE: t_att, rate_topic: t_rate, POSITION: t_pos, command_topic: t_cmd}
    check_clock(log, rate_topic, dt, n, m, topics)
    time = first + dt * np.arange(n)

    x = np.empty((n, 8))
    for j in range(3):
        x[:, j] = np.interp(time, t_att, angles[:, j])
        x[:, 4 + j] = np.interp(time, t_rate, rates[:, j])
    x[:, 3] = np.interp(time, t_pos, vert[:, 0])
    x[:, 7] = np.interp(time, t_pos, vert[:, 1])

    # Zero-order hold: row i gets the last command logged at or before time[i] (the clock
    # starts at or after the first command, so no row is before it).
    held = _hold(time, t_cmd, raw)
    window = raw[(t_cmd >= first) & (t_cmd <= last)]
    distinct = [np.unique(c[np.isfinite(c)]).size for c in window.T]
    active = np.flatnonzero(np.array(distinct) > DRIVEN_VALUES)
    if outputs < m or set(active.tolist()) != set(range(m)):
        raise ConfigError(
            f"{log.path}: {command_topic} drives {active.size} motor outputs "
            f"({', '.join(f'{base}[{j}]' for j in active) or 'none'}) in the flight window, "
            f"the airframe has {m} rotors (log.motors maps {base}[0..{m - 1}])"
        )
    command = np.empty((n, m))
    for j, rotor in enumerate(settings.motors):
        command[:, rotor - 1] = held[:, j]
    outputs_of = {rotor: j for j, rotor in enumerate(settings.motors)}
    command_fields = [(command_topic, f"{base}[{outputs_of[r + 1]}]") for r in range(m)]
    # NaN is a stopped motor; an infinite command is damage (clipped, it was full throttle).
    check_finite(log, time, np.where(np.isinf(command), command, 0.0), command_fields)

    info: dict[str, Any] = {"model": settings.thrust.model}
    if command_topic == "actuator_outputs":
        lo, hi, source = pwm_limits(log, settings, m)
        order = np.array(settings.motors) - 1
        lo_r, hi_r = np.empty(m), np.empty(m)
        lo_r[order], hi_r[order] = lo, hi
        throttle = np.clip((command - lo_r) / (hi_r - lo_r), 0.0, 1.0)
        stopped = ~(command >= lo_r)  # below the minimum PWM (disarmed) or not a number
        info.update(pwm_min=lo_r.tolist(), pwm_max=hi_r.tolist(), pwm_source=sorted(set(source)))
    else:
        stopped = np.isnan(command)  # PX4 logs a stopped motor as NaN
        throttle = np.clip(np.nan_to_num(command, nan=0.0), 0.0, 1.0)
    parameters = _thrust_parameters(log, settings.thrust, info)
    check_thrust_model(settings.thrust, f_max, parameters, "log.thrust")
    voltage, ratio = _compensation(log, settings.thrust, time, info)
    f = thrust(settings.thrust, throttle, np.asarray(f_max)[None, :], parameters, ratio)
    f[stopped] = 0.0
    info["stop_below"] = settings.thrust.stop_below
    rate = RATE_FIELDS[rate_topic]
    states = [(ATTITUDE, "q")] * 3 + [(POSITION, "z")]
    states += [(rate_topic, f"{rate}[{i}]") for i in range(3)] + [(POSITION, "vz")]
    check_finite(log, time, x, states)
    check_finite(log, time, f, command_fields)
    return FlightLog(
        time=time,
        dt=dt,
        x=x,
        f=f,
        command=command,
        command_topic=command_topic,
        rate_topic=rate_topic,
        window=(float(first), float(last)),
        window_source=window_source,
        identity=log.identity,
        voltage=voltage,
        reference=setpoints(log, time, x[:, 2]),
        hover_thrust=hover_thrust(log, time),
        specific_force=specific_force(log, time),
        status=_held(log, STATUS, ["nav_state", "arming_state"], time),
        saturation=_held(log, MOTOR_LIMITS, ["saturation_status"], time)[:, 0],
        thrust_info=info,
        messages=log.messages,
    )


def _thrust_parameters(log: RawLog, model: ThrustModel, info: dict[str, Any]) -> dict[str, Any]:
    """The model's parameters: the config's, else (for a key with a log parameter, such as
    thr_mdl_fac's fac) the log's; `info` records each such value and where it came from."""
    out = dict(model.parameters)
    for name, parameter in THRUST_MODELS[model.model].log_parameters.items():
        if out[name] is not None:
            info[f"{name}_source"] = "config"
        elif parameter in log.parameters:
            out[name], info[f"{name}_source"] = (
                log.parameters[parameter],
                f"log parameter {parameter}",
            )
        else:
            raise ConfigError(
                f"log.thrust.{name}: not given, and {log.path} has no {parameter} parameter"
            )
        info[name] = out[name]
    return out


def _compensation(
    log: RawLog, model: ThrustModel, time: np.ndarray, info: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray | float]:
    """(the battery voltage on the clock, V / V_ref per row as a column or 1.0): compensated
    only when log.thrust.voltage is given and the log has a voltage; rows without one keep
    the uncompensated curve (ratio 1)."""
    voltage, source = battery_voltage(log, time)
    known = np.isfinite(voltage)
    applied = model.voltage is not None and bool(known.any())
    info.update(voltage_ref=model.voltage, voltage_applied=applied, voltage_source=source)
    if not applied:
        return voltage, 1.0
    assert model.voltage is not None
    info["voltage_rows"] = int(known.sum())
    return voltage, np.where(known, voltage / model.voltage, 1.0)[:, None]


def read_flight_log(path: str | Path, settings: LogSettings, f_max: np.ndarray) -> FlightLog:
    """Reads and aligns one log (a `.ulg` file or a ulog2csv folder)."""
    return align(read_raw(path), settings, f_max)
