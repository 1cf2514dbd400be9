"""Synthetic ArduCopter DataFlash logs with known truth for the tests, written from the format's
description (ArduPilot's LogStructure: a 0xA3 0x95 header, a message id, the packed fields; FMT
records, id 128, declare every message's name, field types and labels), independently of
pymavlink, which has to read them back.

`flight_log` writes a `quadcap.scenario.simulate` run of a quad X as ArduCopter would log it:
the mixer's demands (RATE ROut/POut/YOut, CTUN ThO) are the allocation of the simulated thrust
commands through AP_MotorsMatrix's factors, written here from its definition (roll factor
cos(angle + 90 deg), pitch cos(angle), yaw +-1, each scaled to a largest magnitude of 0.5), and
the outputs (RCOU) are the commands through ArduCopter's thrust curve; a motor taken away
from the mixer logs the forced output instead.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

HEADER = b"\xa3\x95"
FMT_ID = 128
# DataFlash field types (LogStructure.h) used here: their struct codes
TYPES = {"Q": "Q", "B": "B", "H": "H", "f": "f", "I": "I", "N": "16s", "Z": "64s", "M": "B"}

CURVE = {"MOT_THST_EXPO": 0.65, "MOT_SPIN_MIN": 0.15, "MOT_SPIN_MAX": 0.95}
PWM = (1000.0, 2000.0)
QUAD_X = ((45.0, 1), (-135.0, 1), (-45.0, -1), (135.0, -1))  # ArduCopter's motor order


class Writer:
    """Messages in the order written, each type declared by its FMT record first."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.ids: dict[str, tuple[int, str]] = {}

    def declare(self, name: str, fmt: str, labels: str) -> None:
        msg_id = len(self.ids) + 1
        self.ids[name] = (msg_id, fmt)
        length = 3 + struct.calcsize("<" + "".join(TYPES[c] for c in fmt))
        payload = struct.pack(
            "<BB4s16s64s", msg_id, length, name.encode(), fmt.encode(), labels.encode()
        )
        self.parts.append(HEADER + bytes([FMT_ID]) + payload)

    def write(self, name: str, *values: Any) -> None:
        msg_id, fmt = self.ids[name]
        packed = [v.encode() if isinstance(v, str) else v for v in values]
        self.parts.append(
            HEADER + bytes([msg_id]) + struct.pack("<" + "".join(TYPES[c] for c in fmt), *packed)
        )

    def save(self, path: Path) -> Path:
        path.write_bytes(b"".join(self.parts))
        return path


FORMATS = {
    "PARM": ("QNf", "TimeUS,Name,Value"),
    "MSG": ("QZ", "TimeUS,Message"),
    "MODE": ("QMBB", "TimeUS,Mode,ModeNum,Rsn"),
    "EV": ("QB", "TimeUS,Id"),
    "ATT": ("Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"),
    "IMU": ("QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
    "RATE": ("Qfffffffff", "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut"),
    "CTUN": ("Qffffff", "TimeUS,ThO,ThH,Alt,DAlt,CRt,DCRt"),
    "PSCD": ("Qffff", "TimeUS,TPD,PD,TVD,VD"),
    "BAT": ("QBf", "TimeUS,Instance,Volt"),
    "MOTB": ("Qfff", "TimeUS,LiftMax,BatVolt,ThLimit"),
    "RCOU": ("QHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8"),
}


def factors(rotors: tuple[tuple[float, int], ...] = QUAD_X) -> np.ndarray:
    """m x 3 roll, pitch and yaw factors of AP_MotorsMatrix, each scaled to at most 0.5."""
    angle = np.radians([a for a, _ in rotors])
    f = np.column_stack([np.cos(angle + np.pi / 2), np.cos(angle), [s for _, s in rotors]])
    f[:, :2] *= 0.5 / np.abs(f[:, :2]).max()
    f[:, 2] *= 0.5 / np.abs(f[:, 2]).max()
    return f


def pwm_of_share(share: np.ndarray) -> np.ndarray:
    """ArduCopter's output for thrust share T: (1 - e) a + e a^2 = T, PWM on spin_min .. max."""
    e, lo, hi = CURVE["MOT_THST_EXPO"], CURVE["MOT_SPIN_MIN"], CURVE["MOT_SPIN_MAX"]
    t = np.clip(share, 0.0, 1.0)
    a = ((e - 1.0) + np.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)
    return PWM[0] + (PWM[1] - PWM[0]) * (lo + (hi - lo) * a)


def flight_log(
    path: Path,
    run: Any,
    f_max: float,
    taken: tuple[int, float, str] | None = None,
    parameter_message: bool = True,
    firmware: str = "ArduCopter V4.2.0-dev (synthetic)",
    frame_class: int = 1,
    boot: float = 60.0,
) -> Path:
    """A simulated quad X flight as an ArduCopter log; row i of the run is at boot + t s.
    `taken` = (motor, sim time, "off" or "held"): from then its output is 1000 us (off) or
    1500 us (held), and with `parameter_message` the log says SERVOn_FUNCTION became 1."""
    r = run.result
    t_sim, x, f_c = np.asarray(r.time), np.asarray(r.x), np.asarray(r.f_c)
    share = f_c / f_max
    fac = factors()
    # the demands whose allocation the commands are: share = ThO + fac [R, P, Y]
    design = np.column_stack([np.ones(len(fac)), fac])
    demands = np.linalg.lstsq(design, share.T, rcond=None)[0].T  # n x 4: ThO, R, P, Y
    pwm = np.round(pwm_of_share(share))
    if taken is not None:
        motor, at, kind = taken
        pwm[t_sim >= at, motor - 1] = 1000.0 if kind == "off" else 1500.0
    w = Writer()
    for name, (fmt, labels) in FORMATS.items():
        w.declare(name, fmt, labels)

    def us(t: float) -> int:
        return int(round((boot + t) * 1e6))

    parameters = {
        "FRAME_CLASS": frame_class,
        "FRAME_TYPE": 1,
        "MOT_PWM_MIN": PWM[0],
        "MOT_PWM_MAX": PWM[1],
        "MOT_BAT_VOLT_MAX": 12.8,
        "MOT_BAT_VOLT_MIN": 9.6,
        "MOT_THST_HOVER": float(np.median(demands[:, 0])),
        **CURVE,
        **{f"SERVO{n}_FUNCTION": 32 + n for n in range(1, 5)},
    }
    for name, value in parameters.items():
        w.write("PARM", us(0.0), name, float(value))
    w.write("MSG", us(0.0), firmware)
    w.write("MSG", us(0.0), "Frame: QUAD/X")
    w.write("MODE", us(0.0), 4, 4, 2)
    w.write("EV", us(0.0), 28)  # NOT_LANDED: the run starts in the air
    deg = 180.0 / np.pi
    fast = np.arange(0.0, t_sim[-1], 0.02)  # IMU at 50 Hz, the rest at 10 Hz
    slow = set(np.round(np.arange(0.0, t_sim[-1], 0.1), 6).tolist())
    moved = False
    for t in fast:
        i = int(np.searchsorted(t_sim, t))
        xi = x[i]
        if taken is not None and parameter_message and not moved and t >= taken[1] - 0.02:
            w.write("PARM", us(t), f"SERVO{taken[0]}_FUNCTION", 1.0)
            moved = True
        w.write("IMU", us(t), 0, xi[4], xi[5], xi[6], 0.0, 0.0, -9.8)
        if round(t, 6) not in slow:
            continue
        phi, theta, psi = xi[:3] * deg
        w.write("ATT", us(t), phi, phi, theta, theta, psi, psi)
        d = demands[i]
        w.write("RATE", us(t), 0.0, xi[4] * deg, d[1], 0.0, xi[5] * deg, d[2], 0.0, 0.0, d[3])
        w.write("CTUN", us(t), d[0], 0.45, xi[3], 10.0, xi[7] * 100.0, 0.0)
        w.write("PSCD", us(t), -10.0, -xi[3], 0.0, -xi[7])
        w.write("BAT", us(t), 0, 12.8)
        w.write("MOTB", us(t), 1.0, 1.0, 1.0)
        w.write("RCOU", us(t), *[int(v) for v in pwm[i]], 0, 0, 0, 0)
    return w.save(path)
