"""Outputs that stop following the mixer: each logged motor output against the autopilot's own
allocation of its logged demands (docs/method.md §9.12).

A health estimate that takes the logged output as the rotor's command cannot see an output that
was forced (a motor switched off at its output, an output held by a pass-through or a stuck
servo channel): the motor does what the output says, so commanded and delivered agree, while
the autopilot has lost that actuator. What shows it is that the output no longer is the
mixer's allocation of what the controller asked for. ArduCopter logs both: its rate
controller's outputs (RATE ROut, POut, YOut), the throttle (CTUN ThO) and the battery scaling
(MOTB BatVolt) beside the outputs (RCOU), in the same loop.

ArduCopter's mixer (AP_MotorsMatrix) gives motor i the thrust share
    T_i = ThO + ROut r_i + POut p_i + YOut y_i
with r_i = cos(angle + 90 deg), p_i = cos(angle), y_i = +-1 (CCW, CW), each set scaled so that
its largest magnitude is 0.5, as long as no T_i leaves [0, 1] (where it does, the mixer scales
the attitude demands down and moves the throttle, and the allocation is not linear). The
output then is PWM = PWM_min + (PWM_max - PWM_min)(spin_min + (spin_max - spin_min) a / v),
with (1 - expo) a + expo a^2 = T_i and v = BatVolt. Read backwards, each logged output gives
the share it delivers, and the residual share - T_i is the output's departure from the mixer.

Four departures, each a phase of an output event (the event's onset is its first phase's):
- reassigned: the log itself says the output stopped being the motor (ArduCopter's
  SERVOn_FUNCTION of its channel set to another function in flight);
- held: OUTPUT_HELD samples in a row at one value that is not a limit of the mixer
  (spin_min's or spin_max's PWM) while the allocation moves by more than the threshold;
- off: the output below spin_min's PWM while the vehicle flies and the other motors run
  (ArduCopter never drives an armed motor below it; a disarm drops them all);
- away: the residual beyond the threshold on ROWS_AWAY rows in a row where the allocation
  is linear.
The threshold is Z_AWAY times the residual's robust scatter over the rows where the allocation
is linear (its median over motors and rows is a common offset, such as the air density's
correction of the throttle, and is removed first), and never below the share of one
microsecond of PWM (the outputs' resolution). On the twenty ArduPilot SITL flights of the
labelled data set the healthy scatter is 0.0006-0.0009 of full thrust, its largest healthy
excursion 4.3 to 5.7 times that (method.md §9.12 has the table).

PX4 logs its rate controller's demands too: `actuator_controls_0` (roll, pitch, yaw, thrust,
PX4 <= 1.13) or `vehicle_torque_setpoint` and `vehicle_thrust_setpoint` (thrust -z, PX4 >= 1.14).
Its multicopter mixer gives output i the thrust share
    T_i = thrust t_i + roll r_i + pitch p_i + yaw y_i
with the factors the pseudo-inverse of the geometry's effectiveness, the roll and pitch columns
divided by the largest length of a rotor's (r_i, p_i), yaw and thrust each by its largest
magnitude (px4_factors; a quad X gets PX4's table, +-0.707, +-1, 1), linear while every T_i is
inside [0, 1] (outside it the mixer cuts thrust, then roll and pitch, then yaw). PX4 <= 1.13
outputs PWM = PWM_min + (PWM_max - PWM_min) u with (1 - THR_MDL_FAC) u + THR_MDL_FAC u^2 = T_i;
PX4 >= 1.14 logs T_i itself (`actuator_motors`, its output driver applies THR_MDL_FAC). The
check (departures, output_events) is the same rule for both autopilots; PX4 has no reassigned
phase (it does not log an output taken from the mixer).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from quadcap.config import COMMAND_TOPICS, Config, LogSettings
from quadcap.dataflash import MOTOR_FUNCTION, frame_rotors
from quadcap.flightlog import (
    COMMAND_FIELDS,
    RawLog,
    first_present,
    flight_window,
    pwm_limits,
)
from quadcap.schema import ConfigError

Z_AWAY = 8.0  # the residual's robust scatter times this is the threshold of "away"
# The share of a motor's attitude demand, and of its demand's change since the last sample,
# that the output may miss without a departure being called: ArduCopter scales the attitude
# demands down where they do not fit (rpy_scale) and limits yaw to its headroom, and the
# logged output and demands are a loop and a filter apart, none of which the linear
# allocation models.
ATTITUDE_SLACK = 0.5
LIFTING = 0.1  # demands above this share give the outputs' gain over the allocation
ROWS_AWAY = 2  # rows in a row beyond the tolerance before a departure counts
OUTPUT_HELD = 3  # samples in a row at one value: held (0.2 s at ArduCopter's 10 Hz RCOU)
FOLLOWING_AGAIN = 1.0  # s of following the mixer after the last departure ends an event
MAD_SD = 1.4826  # robust standard deviation of a normal sample from its median deviation


@dataclass
class Allocation:
    """The logged outputs beside the mixer's allocation of the logged demands, per output
    sample (`time`, s of the log clock), motors in the airframe's order."""

    time: np.ndarray  # n
    output: np.ndarray  # n x m logged output, us of PWM
    share: np.ndarray  # n x m the thrust share each output delivers (the mixer's units)
    demand: np.ndarray  # n x m the mixer's allocation of the logged demands
    attitude: np.ndarray  # n x m its attitude part (roll, pitch and yaw demands)
    at_limit: np.ndarray  # n x m output at the mixer's own floor or ceiling
    below_floor: np.ndarray  # n x m output below the mixer's floor (spin_min's PWM)
    resolution: float  # the share of one us of PWM at hover, for the threshold's floor
    # expo, spin_min, spin_max, PWM min, max (per output where PX4's limits differ)
    curve: tuple[float, float, float, float | np.ndarray, float | np.ndarray]
    battery: np.ndarray  # n BatVolt, ArduCopter's voltage scaling of the curve (PX4: 1)
    topic: str = "actuator_outputs"  # the outputs' topic and field (PX4 >= 1.14: actuator_motors)
    field: str = "output"

    @property
    def linear(self) -> np.ndarray:
        """n: every demand inside [0, 1], where the allocation is linear."""
        return np.all((self.demand > 0.0) & (self.demand < 1.0), axis=1)

    def output_of(self, share: np.ndarray) -> np.ndarray:
        """The PWM (us) that gives thrust `share` (n x m, clipped to [0, 1]) by the curve."""
        expo, spin_min, spin_max, lo, hi = self.curve
        share = np.clip(share, 0.0, 1.0)
        if expo == 0.0:
            a = share
        else:
            a = ((expo - 1.0) + np.sqrt((1.0 - expo) ** 2 + 4.0 * expo * share)) / (2.0 * expo)
        actuator = spin_min + (spin_max - spin_min) * np.clip(a / self.battery[:, None], 0, 1)
        return lo + (hi - lo) * actuator


def _factors(rotors: list[tuple[float, int]]) -> np.ndarray:
    """m x 3 roll, pitch and yaw factors of AP_MotorsMatrix for rotors (angle deg, spin),
    each column scaled to a largest magnitude of 0.5 (its normalise_rpy_factors)."""
    angle = np.radians([a for a, _ in rotors])
    roll, pitch = np.cos(angle + np.pi / 2), np.cos(angle)
    yaw = np.array([float(s) for _, s in rotors])
    rp = max(np.abs(roll).max(), np.abs(pitch).max())
    return np.column_stack([roll * 0.5 / rp, pitch * 0.5 / rp, yaw * 0.5 / np.abs(yaw).max()])


def _on(t: np.ndarray, columns: dict[str, np.ndarray], name: str) -> np.ndarray:
    """A field sampled at the output times `t` (the same loop logs both; interpolated where a
    sample is off by a few microseconds)."""
    order = np.argsort(columns["timestamp"], kind="stable")
    return np.interp(t, columns["timestamp"][order] * 1e-6, columns[name][order])


def ardupilot_allocation(raw: RawLog, rotors: list[tuple[float, int]]) -> Allocation | None:
    """The Allocation of an ArduCopter log, or None where the log lacks RATE, CTUN or MOTB."""
    needed = {"RATE": ("ROut", "POut", "YOut"), "CTUN": ("ThO",), "MOTB": ("BatVolt",)}
    for name, fields in needed.items():
        columns = raw.topics.get((name, 0))
        if columns is None or any(f not in columns for f in fields):
            return None
    p = raw.parameters
    try:
        expo, spin_min, spin_max = (p[k] for k in ("MOT_THST_EXPO", "MOT_SPIN_MIN", "MOT_SPIN_MAX"))
    except KeyError as exc:
        raise ConfigError(f"{raw.path}: no {exc.args[0]} parameter (ArduCopter's mixer)") from None
    lo = next((p[k] for k in ("MOT_PWM_MIN", "RC3_MIN") if p.get(k, 0.0) > 0.0), 1000.0)
    hi = next((p[k] for k in ("MOT_PWM_MAX", "RC3_MAX") if p.get(k, 0.0) > 0.0), 2000.0)
    outputs = raw.topics[("actuator_outputs", 0)]
    m = len(rotors)
    t = outputs["timestamp"] * 1e-6
    out = np.column_stack([outputs[f"output[{k}]"] for k in range(m)])
    rate, ctun, motb = (raw.topics[(n, 0)] for n in ("RATE", "CTUN", "MOTB"))
    demands = np.column_stack([_on(t, rate, f) for f in ("ROut", "POut", "YOut")])
    throttle, volt = _on(t, ctun, "ThO"), _on(t, motb, "BatVolt")
    attitude = demands @ _factors(rotors).T
    demand = throttle[:, None] + attitude
    actuator = (out - lo) / (hi - lo)
    a = (actuator - spin_min) / (spin_max - spin_min) * volt[:, None]
    share = (1.0 - expo) * a + expo * a**2
    floor_pwm, ceiling_pwm = lo + spin_min * (hi - lo), lo + spin_max * (hi - lo)
    at_limit = (np.abs(out - floor_pwm) <= 1.0) | (np.abs(out - ceiling_pwm) <= 1.0)
    a_hover = 0.5
    resolution = ((1.0 - expo) + 2.0 * expo * a_hover) / ((hi - lo) * (spin_max - spin_min))
    return Allocation(
        time=t,
        output=out,
        share=share,
        demand=demand,
        attitude=attitude,
        at_limit=at_limit,
        below_floor=out < floor_pwm - 1.0,
        resolution=float(resolution),
        curve=(float(expo), float(spin_min), float(spin_max), float(lo), float(hi)),
        battery=volt,
    )


# ---------------------------------------------------------------- PX4

SAME_CYCLE = 0.001  # s: a demand logged this shortly before an output is the one it mixed
PX4_THR_MDL_FAC = 0.0  # PX4's default thrust model factor, where the log has no parameters


def px4_factors(rotors: list[tuple[float, float, int, float]]) -> np.ndarray:
    """m x 4 thrust, roll, pitch and yaw factors of PX4's multicopter mixer for rotors (angle
    deg from body x towards y, arm m, spin, k_mu m): the pseudo-inverse of the effectiveness
    [1, -arm sin, arm cos, spin k_mu], roll and pitch divided by the largest length of a
    rotor's (roll, pitch) pair, thrust and yaw each by its largest magnitude."""
    angle = np.radians([r[0] for r in rotors])
    arm = np.array([r[1] for r in rotors], dtype=float)
    yaw = np.array([r[2] * r[3] for r in rotors], dtype=float)
    effectiveness = np.vstack(
        [np.ones(len(rotors)), -arm * np.sin(angle), arm * np.cos(angle), yaw]
    )
    if not np.all(np.isfinite(effectiveness)) or np.linalg.matrix_rank(effectiveness) < 4:
        raise ConfigError(f"airframe: its {len(rotors)} rotors cannot make roll, pitch and yaw")
    mix = np.linalg.pinv(effectiveness)
    rp = np.hypot(mix[:, 1], mix[:, 2]).max()
    scale = [np.abs(mix[:, 0]).max(), rp, rp, np.abs(mix[:, 3]).max()]
    return mix / np.array(scale)


def _demand_on(t: np.ndarray, columns: dict[str, np.ndarray], name: str) -> np.ndarray:
    """A demand at the output times `t`: the sample the mixer used where the log kept it (the
    last one at most SAME_CYCLE before), else interpolated between the logged ones (a logger
    that samples the loop more slowly than it runs)."""
    order = np.argsort(columns["timestamp"], kind="stable")
    tc, values = columns["timestamp"][order] * 1e-6, np.asarray(columns[name], float)[order]
    k = np.searchsorted(tc, t, side="right") - 1
    held = values[np.clip(k, 0, len(tc) - 1)]
    same = (k >= 0) & (t - tc[np.clip(k, 0, len(tc) - 1)] <= SAME_CYCLE)
    return np.where(same, held, np.interp(t, tc, values))


def px4_demands(raw: RawLog, t: np.ndarray) -> tuple[np.ndarray, str] | None:
    """(n x 4 thrust, roll, pitch, yaw demands at the output times `t`, their topics), or None
    where the log has neither PX4's actuator_controls_0 nor its torque and thrust set-points."""
    controls = raw.topics.get(("actuator_controls_0", 0))
    names = [f"control[{k}]" for k in (3, 0, 1, 2)]
    if controls is not None and all(n in controls for n in names):
        return np.column_stack([_demand_on(t, controls, n) for n in names]), "actuator_controls_0"
    torque = raw.topics.get(("vehicle_torque_setpoint", 0))
    thrust = raw.topics.get(("vehicle_thrust_setpoint", 0))
    axes = [f"xyz[{k}]" for k in range(3)]
    if torque is None or thrust is None or any(a not in torque for a in axes):
        return None
    if "xyz[2]" not in thrust:
        return None
    columns = [-_demand_on(t, thrust, "xyz[2]"), *(_demand_on(t, torque, a) for a in axes)]
    return np.column_stack(columns), "vehicle_torque_setpoint, vehicle_thrust_setpoint"


def px4_allocation(
    raw: RawLog, rotors: list[tuple[float, float, int, float]], settings: LogSettings
) -> tuple[Allocation, str] | None:
    """(the Allocation of a PX4 log, the demands' topics), outputs in motor-output order with
    `rotors` (angle, arm, spin, k_mu) the rotor each drives; None without PX4's demands."""
    topic = first_present(raw, settings.commands, COMMAND_TOPICS, "motor command")
    field, m = COMMAND_FIELDS[topic], len(rotors)
    outputs = raw.topics[(topic, 0)]
    missing = [k for k in range(m) if f"{field}[{k}]" not in outputs]
    if missing:
        raise ConfigError(f"{raw.path}: {topic} has no {field}[{missing[0]}] ({m} motors)")
    t = outputs["timestamp"] * 1e-6
    out = np.column_stack([np.asarray(outputs[f"{field}[{k}]"], float) for k in range(m)])
    found = px4_demands(raw, t)
    if found is None:
        return None
    demands, source = found
    factors = px4_factors(rotors)
    attitude = demands[:, 1:] @ factors[:, 1:].T
    demand = demands[:, :1] * factors[:, 0] + attitude
    lo: float | np.ndarray
    hi: float | np.ndarray
    if topic == "actuator_motors":  # the allocation's own output, before the thrust model
        fac, lo, hi, unit = 0.0, 0.0, 1.0, float(np.finfo(np.float32).eps)
        share = out
        below = ~(out >= -unit)  # NaN: disarmed
    else:
        fac = float(raw.parameters.get("THR_MDL_FAC", PX4_THR_MDL_FAC))
        lo_, hi_, _ = pwm_limits(raw, settings, m)
        lo, hi = (float(lo_[0]), float(hi_[0])) if np.ptp(lo_) == np.ptp(hi_) == 0 else (lo_, hi_)
        u = (out - lo_) / (hi_ - lo_)
        share = (1.0 - fac) * u + fac * u**2
        unit = 1.0
        below = out < lo_ - unit
    lo_arr, hi_arr = np.broadcast_to(lo, (m,)), np.broadcast_to(hi, (m,))
    at_limit = (np.abs(out - lo_arr) <= unit) | (np.abs(out - hi_arr) <= unit)
    # the share of one unit of output at half throttle (PWM: 1 us; normalised: float32's)
    resolution = float(np.max(unit / (hi_arr - lo_arr)))
    return (
        Allocation(
            time=t,
            output=out,
            share=share,
            demand=demand,
            attitude=attitude,
            at_limit=at_limit,
            below_floor=below,
            resolution=resolution,
            curve=(fac, 0.0, 1.0, lo, hi),
            battery=np.ones(len(t)),
            topic=topic,
            field=field,
        ),
        source,
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[a, b) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def departures(alloc: Allocation, flying: np.ndarray) -> dict[str, Any]:
    """Per output sample and motor, which departure (held, off, away) it shows, while
    `flying` (n): the masks, the tolerance's parts and the gain and scatter they came from."""
    usable = flying & alloc.linear
    n, m = alloc.share.shape
    lifting = usable[:, None] & (alloc.demand > LIFTING)
    gain, scatter = 1.0, 0.0
    if lifting.sum() >= 10:
        gain = float(np.median(alloc.share[lifting] / alloc.demand[lifting]))
        residual = alloc.share - gain * alloc.demand
        scatter = MAD_SD * float(np.median(np.abs(residual[usable])))
    residual = alloc.share - gain * alloc.demand
    floor = max(Z_AWAY * scatter, Z_AWAY * alloc.resolution / np.sqrt(12.0))
    change = np.vstack([np.zeros((1, m)), np.abs(np.diff(alloc.demand, axis=0))])
    tolerance = floor + ATTITUDE_SLACK * gain * (np.abs(alloc.attitude) + change)
    beyond = (np.abs(residual) > tolerance) & usable[:, None]
    away = np.zeros((n, m), dtype=bool)
    for j in range(m):
        for a, b in _runs(beyond[:, j]):
            if b - a >= ROWS_AWAY:
                away[a:b, j] = True
    others_run = (~alloc.below_floor).sum(axis=1) >= 1
    off = alloc.below_floor & flying[:, None] & others_run[:, None]
    # Once one output has departed, the allocation of the others is no longer the nominal one
    # (ArduCopter's motor-lost mixing raises the throttle and drops the lost motor from its
    # limits): only held and off, which no mixing produces, count after the first departure.
    first = np.flatnonzero((away | off).any(axis=1))
    if first.size:
        for j in range(m):
            own = np.flatnonzero(away[:, j] | off[:, j])
            if own.size and own[0] > first[0]:
                away[first[0] :, j] = False
    held = np.zeros((n, m), dtype=bool)
    same = np.vstack([np.zeros((1, m), dtype=bool), np.diff(alloc.output, axis=0) == 0])
    for j in range(m):
        # a run of equal values: the sample before the first `same` starts it
        for a, b in _runs(same[:, j]):
            start = a - 1
            if b - start < OUTPUT_HELD or alloc.at_limit[start, j] or alloc.below_floor[start, j]:
                continue
            rows = np.arange(start, b)[usable[start:b]]
            if len(rows) < OUTPUT_HELD:
                continue
            moved = np.ptp(gain * alloc.demand[rows, j])
            if moved > floor + ATTITUDE_SLACK * gain * np.ptp(alloc.attitude[rows, j]):
                held[start:b, j] = True
    return {
        "held": held,
        "off": off,
        "away": away,
        "gain": gain,
        "scatter": scatter,
        "threshold": floor,
    }


PHASES = ("reassigned", "held", "off", "away")


def reassigned(raw: RawLog, flying_from: float) -> dict[int, tuple[float, str]]:
    """Motor (1-based) -> (time, message) where the log says its output stopped being that
    motor while the vehicle flew: ArduCopter's SERVOn_FUNCTION of the motor's channel set to
    another function (a script or the ground station taking the output away from the mixer)."""
    channels = [int(c[1:]) for c in str(raw.identity.get("motor_channels", "")).split()]
    out: dict[int, tuple[float, str]] = {}
    for msg in raw.messages:
        name = str(msg.get("name", ""))
        if msg.get("source") != "PARM" or not name.startswith("SERVO"):
            continue
        if not name.endswith("_FUNCTION") or msg["time"] < flying_from:
            continue
        try:
            channel = int(name[len("SERVO") : -len("_FUNCTION")])
        except ValueError:
            continue
        if channel in channels:
            motor = channels.index(channel) + 1
            if msg["value"] != MOTOR_FUNCTION + motor - 1 and motor not in out:
                out[motor] = (float(msg["time"]), str(msg["text"]))
    return out


def output_events(
    alloc: Allocation,
    flying: np.ndarray,
    taken: dict[int, tuple[float, str]] | None = None,
    autopilot: str = "ArduCopter",
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """(one event per motor whose output stopped following the mixer, what the check used):
    each event's rotor (1-based), onset (s of the log clock, its first departure), end (None:
    never followed again for FOLLOWING_AGAIN s), phases (each departure's first time and, for
    held, the value) and a sentence."""
    d = departures(alloc, flying)
    t = alloc.time
    events = []
    taken = taken or {}
    for j in range(alloc.share.shape[1]):
        any_mark = d["held"][:, j] | d["off"][:, j] | d["away"][:, j]
        phases: list[dict[str, Any]] = []
        if j + 1 in taken:
            phases.append({"kind": "reassigned", "from": taken[j + 1][0], "why": taken[j + 1][1]})
        for k in PHASES[1:]:
            rows = np.flatnonzero(d[k][:, j])
            if rows.size:
                phase: dict[str, Any] = {"kind": k, "from": float(t[rows[0]])}
                if k == "held":
                    phase["value_us"] = float(alloc.output[rows[0], j])
                phases.append(phase)
        if not phases:
            continue
        phases.sort(key=lambda p: p["from"])
        end = None
        if any_mark.any() and j + 1 not in taken:
            last = int(np.flatnonzero(any_mark)[-1])
            after = np.flatnonzero(t > t[last] + FOLLOWING_AGAIN)
            if after.size and flying[last + 1 : after[0] + 1].all():
                end = float(t[last + 1])
        words = {
            "reassigned": "{why}",
            "held": "held at {value_us:.0f} us",
            "off": "off",
            "away": "away from it",
        }
        text = ", ".join(words[p["kind"]].format(**p) + f" from {p['from']:.2f} s" for p in phases)
        events.append(
            {
                "kind": "output",
                "rotor": j + 1,
                "onset": phases[0]["from"],
                "end": end,
                "phases": phases,
                "text": f"rotor {j + 1} output not following the mixer: {text}",
            }
        )
    check = {
        "source": f"{autopilot}'s mixer on its logged demands",
        "gain": d["gain"],
        "scatter": d["scatter"],
        "threshold": d["threshold"],
    }
    return events, check


def check_outputs(
    raw: RawLog,
    motors: tuple[int, ...],
    config: Config | None = None,
) -> tuple[RawLog, list, dict[str, Any]]:
    """(the log with each departed output replaced, from its event's onset, by the output the
    mixer asked for; the output events, rotors by `motors` (log.motors: the rotor of motor
    output k); what the check used). A departed motor's command is then what the autopilot
    asked of it, and its health what it delivered of that: 0 for a motor switched off, what
    the held value gives of the demand for a held one (clipped at 1 where the hold is above
    the demand: the health model has no word for more than asked), and the capability
    follows. ArduCopter's geometry comes from its log (FRAME_CLASS, FRAME_TYPE); PX4's from
    `config` (its airframe's rotors, driven as `motors` says, and its log section: the
    outputs' topic and PWM limits). Logs without the autopilot's demands pass unchanged."""
    none = {"source": None}
    autopilot = raw.identity.get("autopilot")
    if autopilot == "ardupilot":
        p = raw.parameters
        frame = frame_rotors(int(p["FRAME_CLASS"]), int(p.get("FRAME_TYPE", 1)), f"{raw.path}: ")
        alloc = ardupilot_allocation(raw, frame)
        if alloc is None:
            return raw, [], {**none, "why": "the log has no RATE, CTUN or MOTB messages"}
        first, last = flight_window(raw)
        flying = (alloc.time >= first) & (alloc.time <= last)
        events, check = output_events(alloc, flying, reassigned(raw, first))
    else:
        if config is None:
            return raw, [], {**none, "why": "PX4's mixer needs the airframe's geometry"}
        rotors = [config.airframe.rotors[r - 1] for r in motors]
        geometry = [(r.angle, r.arm, r.spin, r.k_mu) for r in rotors]
        found = px4_allocation(raw, geometry, config.log)
        if found is None:
            why = "the log has no actuator_controls_0 nor vehicle_torque_setpoint and thrust"
            return raw, [], {**none, "why": why}
        alloc, source = found
        first, last = flight_window(raw)
        flying = (alloc.time >= first) & (alloc.time <= last)
        events, check = output_events(alloc, flying, autopilot="PX4")
        check["source"] = f"PX4's mixer on its logged {source}"
    if not events:
        return raw, [], check
    outputs = dict(raw.topics[(alloc.topic, 0)])
    demanded = alloc.output_of(check["gain"] * alloc.demand)
    for e in events:
        k = e["rotor"] - 1
        name = f"{alloc.field}[{k}]"
        values = np.array(outputs[name], dtype=float)
        after = alloc.time >= e["onset"]
        values[after] = demanded[after, k]
        outputs[name] = values
        e["rotor"] = motors[k]
        e["text"] = e["text"].replace(f"rotor {k + 1} ", f"rotor {motors[k]} ", 1)
    topics = {**raw.topics, (alloc.topic, 0): outputs}
    return replace(raw, topics=topics), events, check
