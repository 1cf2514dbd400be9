"""ArduPilot DataFlash logs (`.bin`, or the text `.log`; read with pymavlink's DFReader) -> the
`flightlog.RawLog` a replay reads, in the vocabulary of PX4's topics (flightlog's names), so
that one clock, one thrust model and one assessment serve both autopilots.

What each topic is made of (ArduCopter 4.x messages; angles in degrees, rates in deg/s):

    vehicle_attitude              ATT Roll, Pitch, Yaw -> q (ZYX)
    vehicle_angular_velocity      IMU (instance 0) GyrX..Z, rad/s: the fastest state message
    sensor_combined               IMU AccX..Z (specific force, m/s^2) and GyrX..Z
    vehicle_local_position        PSCD PD, VD (NED, m, m/s), else CTUN Alt and CRt (cm/s)
    vehicle_local_position_setpoint  PSCD TPD, TVD
    vehicle_attitude_setpoint     ATT DesRoll, DesPitch, DesYaw
    vehicle_rates_setpoint        RATE RDes, PDes, YDes
    actuator_outputs              RCOU, in motor order: output[k] is the channel whose
                                  SERVOn_FUNCTION is motor k + 1 (33 + k) at the log's start
    battery_status                BAT (instance 0) Volt
    hover_thrust_estimate         CTUN ThH (the learned hover throttle)
    vehicle_status                MODE ModeNum as nav_state (ArduCopter's numbers, MODE_NAMES)
                                  and EV ARMED/DISARMED as arming_state (PX4's 2 and 1)
    vehicle_land_detected         EV NOT_LANDED (airborne), LAND_COMPLETE(_MAYBE), DISARMED

The controller's own demands are kept under their ArduPilot names for the mixer check
(`mixer`): RATE (ROut, POut, YOut), CTUN (ThO), MOTB (LiftMax, BatVolt). Parameters are their
values at the log's start; a change later in the log (a script setting SERVOn_FUNCTION, say) is
one of the autopilot's messages (RawLog.messages), beside MSG texts, ERR and EV.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import DFReader

from quadcap.flightlog import RawLog
from quadcap.schema import ConfigError

# The messages the assessment reads. ESC (rotor speed) is not read yet: the SITL logs' RPM is 0
# throughout, and telling a damaged prop from a stopped motor by it is still to be built.
MESSAGES = (
    "ATT", "RATE", "IMU", "CTUN", "PSCD", "BAT", "MOTB", "MODE", "MSG", "EV", "ERR", "PARM",
    "RCOU", "GPS",
)  # fmt: skip

MOTOR_FUNCTION = 33  # SERVOn_FUNCTION of motor 1; motor k is 32 + k (k = 1 .. 12)
MAX_MOTORS = 12

# ArduCopter's flight modes (ModeNum of MODE), for the mode bar and the summary.
MODE_NAMES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE",
    16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS",
    21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID",
    26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}  # fmt: skip

# LogEvent ids of ArduCopter's EV message that the flight window and the summary use.
EVENTS = {
    10: "armed", 11: "disarmed", 15: "auto armed", 17: "land complete maybe",
    18: "land complete", 28: "not landed", 62: "EKF yaw reset",
}  # fmt: skip
EV_ARMED, EV_DISARMED, EV_LAND_MAYBE, EV_LANDED, EV_NOT_LANDED = 10, 11, 17, 18, 28
ERR_THRUST_LOSS = 25  # ERR subsystem: "Potential Thrust Loss" (AP_Motors' thrust-loss check)
ARMING_STANDBY, ARMING_ARMED = 1, 2  # PX4's arming_state values, as flightlog reads them

# Multicopter frames of AP_MotorsMatrix: FRAME_CLASS -> name and FRAME_TYPE -> (name, rotors),
# each rotor (angle in deg from forward towards the right, spin: 1 CCW, -1 CW as quadcap's
# airframes) in ArduPilot's motor order (motor 1 first). Frames whose factors are not those of
# a rotor at an angle (H, V and the raw-factor frames) are left out.
_CCW, _CW = 1, -1
FRAME_CLASSES = {
    1: "QUAD",
    2: "HEXA",
    3: "OCTA",
    4: "OCTAQUAD",
    5: "Y6",
    7: "TRI",
    12: "DODECAHEXA",
}
NOT_MULTICOPTER_CLASSES = {6: "helicopter", 11: "dual helicopter", 13: "quad helicopter"}
FRAMES: dict[tuple[int, int], tuple[str, tuple[tuple[float, int], ...]]] = {
    (1, 0): ("PLUS", ((90, _CCW), (-90, _CCW), (0, _CW), (180, _CW))),
    (1, 1): ("X", ((45, _CCW), (-135, _CCW), (-45, _CW), (135, _CW))),
    (1, 12): ("BF_X", ((135, _CW), (45, _CCW), (-135, _CCW), (-45, _CW))),
    (1, 13): ("DJI_X", ((45, _CCW), (-45, _CW), (-135, _CCW), (135, _CW))),
    (1, 14): ("CW_X", ((45, _CCW), (135, _CW), (-135, _CCW), (-45, _CW))),
    (2, 0): ("PLUS", ((0, _CW), (180, _CCW), (-120, _CW), (60, _CCW), (-60, _CCW), (120, _CW))),
    (2, 1): ("X", ((90, _CW), (-90, _CCW), (-30, _CW), (150, _CCW), (30, _CCW), (-150, _CW))),
    (2, 13): ("DJI_X", ((30, _CCW), (-30, _CW), (-90, _CCW), (-150, _CW), (150, _CCW), (90, _CW))),
    (2, 14): ("CW_X", ((30, _CCW), (90, _CW), (150, _CCW), (-150, _CW), (-90, _CCW), (-30, _CW))),
    (3, 0): (
        "PLUS",
        ((0, _CW), (180, _CW), (45, _CCW), (135, _CCW), (-45, _CCW), (-135, _CCW), (-90, _CW),
         (90, _CW)),
    ),
    (3, 1): (
        "X",
        ((22.5, _CW), (-157.5, _CW), (67.5, _CCW), (157.5, _CCW), (-22.5, _CCW), (-112.5, _CCW),
         (-67.5, _CW), (112.5, _CW)),
    ),
    (3, 13): (
        "DJI_X",
        ((22.5, _CCW), (-22.5, _CW), (-67.5, _CCW), (-112.5, _CW), (-157.5, _CCW), (157.5, _CW),
         (112.5, _CCW), (67.5, _CW)),
    ),
    (3, 14): (
        "CW_X",
        ((22.5, _CCW), (67.5, _CW), (112.5, _CCW), (157.5, _CW), (-157.5, _CCW), (-112.5, _CW),
         (-67.5, _CCW), (-22.5, _CW)),
    ),
}  # fmt: skip


def frame_rotors(frame_class: int, frame_type: int, where: str = "") -> list[tuple[float, int]]:
    """The rotors (angle in [0, 360) deg, spin) of ArduCopter's FRAME_CLASS/FRAME_TYPE in its
    motor order; ConfigError for a frame quadcap does not model, naming both parameters."""
    entry = FRAMES.get((int(frame_class), int(frame_type)))
    if entry is None:
        known = ", ".join(
            f"{FRAME_CLASSES[c]}/{name} ({c}/{t})" for (c, t), (name, _) in sorted(FRAMES.items())
        )
        raise ConfigError(
            f"{where}FRAME_CLASS {frame_class:g} / FRAME_TYPE {frame_type:g}: not a frame "
            f"quadcap models from the log; known: {known} (or give the vehicle in a config)"
        )
    return [(float(angle % 360.0), spin) for angle, spin in entry[1]]


def frame_name(frame_class: int, frame_type: int) -> str:
    entry = FRAMES.get((int(frame_class), int(frame_type)))
    kind = FRAME_CLASSES.get(int(frame_class), f"class {frame_class:g}")
    return f"{kind}/{entry[0] if entry else f'type {frame_type:g}'}"


# ---------------------------------------------------------------- reading


class _Quiet:
    """pymavlink reports damage by printing (bad headers on stderr, skipped bytes on stdout):
    both are caught, and whether anything was said is kept (the log's `damaged`)."""

    def __init__(self) -> None:
        self.text = io.StringIO()

    def __enter__(self) -> _Quiet:
        self._out = contextlib.redirect_stdout(self.text)
        self._err = contextlib.redirect_stderr(self.text)
        self._out.__enter__()
        self._err.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._err.__exit__(*exc)
        self._out.__exit__(*exc)

    @property
    def damaged(self) -> bool:
        return bool(self.text.getvalue().strip())


FAST_INDEX = "PYMAVLINK_FAST_INDEX"


def _open(path: Path, quiet: _Quiet) -> Any:
    """A DFReader of the file (binary, else text by its suffix). Its index is built by the
    Python indexer: the C one (dfindexer) prints damage from C, past Python's streams, onto
    the terminal; the Python one costs 0.04 s more on a 1.5 MB log."""
    reader = DFReader.DFReader_text if path.suffix.lower() == ".log" else DFReader.DFReader_binary
    before = os.environ.get(FAST_INDEX)
    os.environ[FAST_INDEX] = "0"
    try:
        with quiet:
            return reader(str(path), zero_time_base=False)
    except Exception as exc:  # DFReader raises several types for files it cannot parse
        raise ConfigError(f"{path}: not a readable DataFlash log ({exc})") from None
    finally:
        if before is None:
            del os.environ[FAST_INDEX]
        else:
            os.environ[FAST_INDEX] = before


def _messages(path: Path) -> tuple[dict[str, list[dict[str, Any]]], bool]:
    """(every message of MESSAGES in the file, as dicts, by type, in the order logged; whether
    DFReader found damage it stepped over)."""
    quiet = _Quiet()
    reader = _open(path, quiet)
    found: dict[str, list[dict[str, Any]]] = {name: [] for name in MESSAGES}
    try:
        with quiet:
            # every message in turn, the wanted ones kept: DFReader's own type filter
            # (recv_match) seeks per message and costs more than it skips
            while True:
                m = reader.recv_msg()
                if m is None:
                    break
                rows = found.get(m.get_type())
                if rows is not None:
                    rows.append(m.to_dict())
    except Exception as exc:  # a damaged record DFReader cannot step over
        raise ConfigError(f"{path}: damaged DataFlash log ({exc})") from None
    finally:
        with contextlib.suppress(Exception):
            reader.filehandle.close()
    return found, quiet.damaged


def _columns(rows: list[dict[str, Any]], instance_field: str | None = None) -> dict:
    """A message's numeric fields as float arrays (instance 0 only where it has instances), with
    `timestamp` (us, PX4's name) from TimeUS."""
    if instance_field is not None:
        rows = [r for r in rows if int(r.get(instance_field, 0)) == 0]
    if not rows:
        return {}
    names = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and k != "mavpackettype"]
    with np.errstate(invalid="ignore"):
        columns = {k: np.array([r.get(k, np.nan) for r in rows], dtype=float) for k in names}
    columns["timestamp"] = columns.pop("TimeUS")
    return columns


def _quaternion(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of ZYX Euler angles in radians, N x 4."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def _parameters(rows: list[dict[str, Any]]) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """(each parameter's first value, the later changes as messages)."""
    first: dict[str, float] = {}
    changes: list[dict[str, Any]] = []
    for r in rows:
        name, value = str(r["Name"]), float(r["Value"])
        if name not in first:
            first[name] = value
        elif value != (changes_of := {c["name"]: c["value"] for c in changes}).get(
            name, first[name]
        ):
            changes.append(
                {
                    "time": r["TimeUS"] * 1e-6,
                    "source": "PARM",
                    "name": name,
                    "value": value,
                    "text": f"parameter {name} set to {value:g} (was "
                    f"{changes_of.get(name, first[name]):g})",
                }
            )
    return first, changes


def _motor_channels(parameters: dict[str, float]) -> list[int]:
    """The RCOU channel (1-based) of motor 1, 2, ... by SERVOn_FUNCTION at the log's start."""
    channels: dict[int, int] = {}
    for n in range(1, 33):
        function = parameters.get(f"SERVO{n}_FUNCTION")
        if function is not None and MOTOR_FUNCTION <= function < MOTOR_FUNCTION + MAX_MOTORS:
            channels.setdefault(int(function) - MOTOR_FUNCTION + 1, n)
    count = 0
    while count + 1 in channels:
        count += 1
    return [channels[k] for k in range(1, count + 1)]


def _vehicle(path: Path, texts: list[str], parameters: dict[str, float]) -> tuple[str, str]:
    """(firmware line, frame) of an ArduCopter log; ConfigError for any other vehicle."""
    firmware = next((t for t in texts if t.startswith("Ardu")), "")
    for other, kind in (("ArduPlane", "fixed-wing"), ("ArduRover", "rover"), ("ArduSub", "sub")):
        if firmware.startswith(other) or any(t.startswith(other) for t in texts):
            raise ConfigError(
                f"{path}: a {kind} log ({firmware or other}); quadcap assesses multicopters"
            )
    frame_class = parameters.get("FRAME_CLASS")
    if frame_class is None:
        if "Q_FRAME_CLASS" in parameters:
            raise ConfigError(f"{path}: a QuadPlane log; quadcap assesses multicopters")
        raise ConfigError(f"{path}: no FRAME_CLASS parameter: not an ArduCopter log")
    if int(frame_class) in NOT_MULTICOPTER_CLASSES:
        kind = NOT_MULTICOPTER_CLASSES[int(frame_class)]
        raise ConfigError(
            f"{path}: a {kind} log (FRAME_CLASS {frame_class:g}); quadcap assesses multicopters"
        )
    frame = next((t[len("Frame: ") :] for t in texts if t.startswith("Frame: ")), None)
    return firmware, frame or frame_name(int(frame_class), int(parameters.get("FRAME_TYPE", 1)))


GPS_EPOCH = datetime(1980, 1, 6)
GPS_LEAP_SECONDS = 18  # GPS time ahead of UTC since 2017


def _utc_start(gps: dict[str, np.ndarray], first_us: float) -> str | None:
    """The log's start in UTC from the first GPS fix (GWk, GMS at TimeUS), ISO 8601."""
    if not gps or "GWk" not in gps:
        return None
    fixed = np.flatnonzero(gps["GWk"] > 0)
    if not fixed.size:
        return None
    i = int(fixed[0])
    seconds = gps["GWk"][i] * 604800.0 + gps["GMS"][i] / 1e3 - GPS_LEAP_SECONDS
    seconds -= (gps["timestamp"][i] - first_us) / 1e6
    try:
        return (GPS_EPOCH + timedelta(seconds=float(seconds))).isoformat(timespec="seconds")
    except (OverflowError, ValueError):
        return None


def _land_topic(ev: list[dict[str, Any]], first_us: float) -> dict[str, np.ndarray]:
    """vehicle_land_detected from EV: on the ground at the log's start, airborne from
    NOT_LANDED, on the ground again at LAND_COMPLETE or DISARMED (maybe at LAND_COMPLETE_MAYBE,
    cleared by NOT_LANDED)."""
    rows = [(float(first_us), 1.0, 0.0)]  # (time us, landed, maybe_landed)
    for e in ev:
        kind = int(e["Id"])
        if kind == EV_NOT_LANDED:
            rows.append((float(e["TimeUS"]), 0.0, 0.0))
        elif kind in (EV_LANDED, EV_DISARMED):
            rows.append((float(e["TimeUS"]), 1.0, 0.0))
        elif kind == EV_LAND_MAYBE:
            rows.append((float(e["TimeUS"]), rows[-1][1], 1.0))
    t, landed, maybe = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
    return {
        "timestamp": t,
        "landed": landed,
        "maybe_landed": maybe,
    }


def _status_topic(
    mode: list[dict[str, Any]], ev: list[dict[str, Any]], first_us: float
) -> dict[str, np.ndarray]:
    """vehicle_status: ArduCopter's mode number as nav_state, armed from the log's start (a
    DataFlash log of a flight starts at arming by default) until DISARMED, again at ARMED."""
    changes = [(float(m["TimeUS"]), "mode", float(m["ModeNum"])) for m in mode]
    changes += [
        (float(e["TimeUS"]), "arm", float(ARMING_ARMED if e["Id"] == EV_ARMED else ARMING_STANDBY))
        for e in ev
        if int(e["Id"]) in (EV_ARMED, EV_DISARMED)
    ]
    changes.sort(key=lambda c: c[0])
    t, nav, arming = [first_us], [np.nan], [float(ARMING_ARMED)]
    for when, what, value in changes:
        t.append(when)
        nav.append(value if what == "mode" else nav[-1])
        arming.append(value if what == "arm" else arming[-1])
    return {
        "timestamp": np.array(t),
        "nav_state": np.array(nav),
        "arming_state": np.array(arming),
    }


def read_dataflash(path: Path) -> RawLog:
    """One ArduCopter DataFlash log as a RawLog (the module's docstring lists what each topic
    is made of); ConfigError for a file DFReader cannot read, or a vehicle that is not a
    multicopter."""
    found, damaged = _messages(path)
    try:
        return _translate(path, found, damaged)
    except ConfigError:
        raise
    except (KeyError, ValueError) as exc:  # a damaged format record: fields missing or odd
        raise ConfigError(
            f"{path}: damaged DataFlash log (a message without its field {exc})"
        ) from None


def _translate(path: Path, found: dict[str, list[dict[str, Any]]], damaged: bool) -> RawLog:
    texts = [str(m.get("Message", "")) for m in found["MSG"]]
    parameters, changes = _parameters(found["PARM"])
    firmware, frame = _vehicle(path, texts, parameters)
    att, imu, rate = _columns(found["ATT"]), _columns(found["IMU"], "I"), _columns(found["RATE"])
    rcou, ctun = _columns(found["RCOU"]), _columns(found["CTUN"])
    if not att or not imu or not rcou:
        missing = [n for n, c in (("ATT", att), ("IMU", imu), ("RCOU", rcou)) if not c]
        raise ConfigError(f"{path}: no {', '.join(missing)} messages: nothing to assess")
    first_us = min(float(c["timestamp"][0]) for c in (att, imu, rcou))
    topics: dict[tuple[str, int], dict[str, np.ndarray]] = {}

    def put(name: str, timestamp: np.ndarray, fields: dict[str, np.ndarray]) -> None:
        topics[(name, 0)] = {"timestamp": timestamp, **fields}

    deg = math.pi / 180.0
    q = _quaternion(att["Roll"] * deg, att["Pitch"] * deg, att["Yaw"] * deg)
    put("vehicle_attitude", att["timestamp"], {f"q[{i}]": q[:, i] for i in range(4)})
    gyro = {f"xyz[{i}]": imu[f"Gyr{a}"] for i, a in enumerate("XYZ")}
    put("vehicle_angular_velocity", imu["timestamp"], gyro)
    put(
        "sensor_combined",
        imu["timestamp"],
        {
            **{f"gyro_rad[{i}]": imu[f"Gyr{a}"] for i, a in enumerate("XYZ")},
            **{f"accelerometer_m_s2[{i}]": imu[f"Acc{a}"] for i, a in enumerate("XYZ")},
        },
    )
    put(
        "vehicle_attitude_setpoint",
        att["timestamp"],
        {
            "roll_body": att["DesRoll"] * deg,
            "pitch_body": att["DesPitch"] * deg,
            "yaw_body": att["DesYaw"] * deg,
        },
    )
    if rate:
        put(
            "vehicle_rates_setpoint",
            rate["timestamp"],
            {"roll": rate["RDes"] * deg, "pitch": rate["PDes"] * deg, "yaw": rate["YDes"] * deg},
        )
    pscd = _columns(found["PSCD"])
    if pscd:
        put("vehicle_local_position", pscd["timestamp"], {"z": pscd["PD"], "vz": pscd["VD"]})
        put(
            "vehicle_local_position_setpoint",
            pscd["timestamp"],
            {"z": pscd["TPD"], "vz": pscd["TVD"]},
        )
    elif ctun:  # before 4.1: height above home and climb rate (cm/s)
        put(
            "vehicle_local_position",
            ctun["timestamp"],
            {"z": -ctun["Alt"], "vz": -ctun["CRt"] / 100.0},
        )
    channels = _motor_channels(parameters)
    if not channels:
        raise ConfigError(f"{path}: no SERVOn_FUNCTION is a motor (33 ..): no motor outputs")
    absent = [n for n in channels if f"C{n}" not in rcou]
    if absent:
        raise ConfigError(f"{path}: RCOU has no channel C{absent[0]} (a motor's output)")
    put(
        "actuator_outputs",
        rcou["timestamp"],
        {f"output[{k}]": rcou[f"C{n}"] for k, n in enumerate(channels)},
    )
    bat = _columns(found["BAT"], "Instance")
    if bat:
        put("battery_status", bat["timestamp"], {"voltage_v": bat["Volt"]})
    if ctun:
        put(
            "hover_thrust_estimate",
            ctun["timestamp"],
            {"hover_thrust": ctun["ThH"], "valid": np.ones(len(ctun["ThH"]))},
        )
    topics[("vehicle_land_detected", 0)] = _land_topic(found["EV"], first_us)
    topics[("vehicle_status", 0)] = _status_topic(found["MODE"], found["EV"], first_us)
    for name, columns in (("RATE", rate), ("CTUN", ctun), ("MOTB", _columns(found["MOTB"]))):
        if columns:
            topics[(name, 0)] = columns
    messages = [
        {"time": m["TimeUS"] * 1e-6, "source": "MSG", "text": str(m["Message"])}
        for m in found["MSG"]
    ]
    messages += [
        {"time": e["TimeUS"] * 1e-6, "source": "EV", "text": EVENTS[int(e["Id"])]}
        for e in found["EV"]
        if int(e["Id"]) in EVENTS
    ]
    messages += [
        {
            "time": e["TimeUS"] * 1e-6,
            "source": "ERR",
            "text": f"error subsystem {e['Subsys']} code {e['ECode']}"
            + (" (potential thrust loss)" if int(e["Subsys"]) == ERR_THRUST_LOSS else ""),
        }
        for e in found["ERR"]
    ]
    messages += [
        {
            "time": m["TimeUS"] * 1e-6,
            "source": "MODE",
            "text": f"mode {MODE_NAMES.get(int(m['ModeNum']), m['ModeNum'])}",
        }
        for m in found["MODE"]
    ]
    messages += changes
    messages.sort(key=lambda m: m["time"])
    identity = {
        "file": str(path),
        "format": "dataflash",
        "autopilot": "ardupilot",
        "sys_name": firmware.split(" ")[0] if firmware else "ArduCopter",
        "ver_sw": firmware or None,
        "ver_sw_release": None,
        "frame": frame,
        "motor_channels": " ".join(f"C{n}" for n in channels),  # of motor 1, 2, ...
        "start_time": _utc_start(_columns(found["GPS"], "I"), first_us),
        "start_timestamp_us": int(first_us),
        "truncated": damaged,  # DFReader stepped over damaged or cut records
    }
    return RawLog(path, topics, parameters, identity, messages)
