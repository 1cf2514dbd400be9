"""The vehicle from the log (docs/method.md §9.11): the config a replay needs, found in the log
itself, so that `quadcap replay LOG` needs no hand-written vehicle file and a wrong one does not
pass silently.

- Geometry and how to read the motors: one function per autopilot (`AUTOPILOTS`, by
  `RawLog.identity["autopilot"]`) turns the log's parameters into rotors (angle, arm, spin,
  k_mu in the log's motor order) and the config's `log` section (PWM range, thrust curve).
- Mass: a nominal NOMINAL_MASS. The dynamics depend on f/m and moment/J only (method.md §3),
  so thrust and inertia are expressed relative to it and every estimate is the same.
- Thrust scale: f_max such that the first hover's commands carry the weight
  (diagnosis.hover_thrust_scale).
- Inertia: least squares of the angular acceleration (from the rates, band-passed) on the
  moments the commanded thrusts make through B_f, delayed by the motors' response
  (`inertia_ratios`).
- Everything else (estimator, assessment) from documented defaults (`DEFAULTS`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadcap import diagnosis, flightlog
from quadcap.config import Config, EventRule, parse_config, parse_log
from quadcap.flightlog import RawLog
from quadcap.schema import ConfigError

NOMINAL_MASS = 1.0  # kg: any value; thrust (N) and inertia (kg m^2) are relative to it
GRAVITY = 9.81  # m/s^2
NOMINAL_ARM = 0.25  # m, where the log gives no rotor positions (B_f's moment rows scale with it)
NOMINAL_K_MU = 0.05  # m, PX4's CA_ROTORn_KM default, where the log gives none
ASSUMED_FAC = 1.0  # THR_MDL_FAC where the log has no parameters: thrust quadratic in throttle
PX4_PWM = (1000.0, 2000.0)  # us: PX4's PWM_MAIN_MIN/MAX defaults, and its simulated outputs'
SCALE_AGREES = (0.85, 1.15)  # a config's first-hover thrust scale outside this: a warning
ZERO_CONFIG_TRIALS = 2000  # epsilon's trials in a zero-config replay (95 % half-width ~0.022)
# The rotational fit: the band where the commanded moments drive the motion (below, the
# autopilot's disturbance rejection; above, gyro noise through the D term), its upper edge at
# most 0.4 of the command topic's rate (a held command says nothing above its Nyquist rate).
BAND = (2.0, 10.0)  # Hz
DELAYS = np.arange(0.0, 0.0605, 0.004)  # s, pure delay of the thrust after its command
LAGS = (0.0, 0.01, 0.02, 0.04)  # s, first-order motor lag
INFORMATIVE = 0.25  # relative standard error above which a ratio falls back on DEFAULT_RATIO
# J / (m lever) where the fit says nothing (m; lever: B_f's largest moment arm, k_mu for yaw):
# the shared data sets' two vehicles are 0.052-0.098 (x, y) and 1.62-1.69 (z)
DEFAULT_RATIO = (0.07, 0.07, 1.65)
# The estimator and assessment a zero-config replay runs with (the packaged PX4 configs'):
# Q for the unmodelled motion of a real flight, R what PX4's estimator logs, P0, the LQR
# (Bryson's rule, which scales with the vehicle, so epsilon does not depend on the nominal mass).
DEFAULTS: dict[str, Any] = {
    "controller": {"type": "lqr"},
    "estimator": {
        "tuning": "spectral",
        "Q": 0.1,
        "R": [4.0e-6, 4.0e-6, 4.0e-6, 4.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 4.0e-4],
        "P0": 0.001,
    },
    "assessment": {
        "measure": "recovery",
        "T": 0.8,
        "capability_from": "exact",
        "epsilon_trials": {"trials": ZERO_CONFIG_TRIALS},
    },
}


# rho_T's zero-order-hold steps N for a zero-config replay by rotor count: a replay evaluates
# the exact margin at every row of the log with a new health, so the facet table's size sets
# its cost (docs/config.md, "What N costs": at N = 8 a hexacopter's table has 88,792 rows and
# took 4 ms a row, at N = 4 1,196); the packaged quadrotor configs' 8 up to 4 rotors.
REPLAY_STEPS = {4: 8, 5: 6, 6: 4, 7: 3, 8: 3}


def replay_steps(rotors: int) -> int:
    return REPLAY_STEPS.get(rotors, 2)


@dataclass(frozen=True)
class Geometry:
    """What an autopilot's parameters say of the vehicle: rotors (angle deg, arm m, spin,
    k_mu m) in the order of the logged motor outputs, the config's `log` section, and the
    assumptions made where the log is silent."""

    rotors: tuple[tuple[float, float, int, float], ...]
    log: dict[str, Any]
    source: str
    notes: tuple[str, ...] = ()


# ---------------------------------------------------------------- PX4

# PX4's mixer geometries (src/lib/mixer/MultirotorMixer/geometries): (angle deg, spin) in motor
# order; spin +1 is CCW seen from above (a positive reactive yaw torque in FRD).
PX4_LAYOUTS: dict[str, tuple[tuple[float, int], ...]] = {
    "Quad X": ((45, 1), (225, 1), (315, -1), (135, -1)),
    "Quad +": ((90, 1), (270, 1), (0, -1), (180, -1)),
    "Hexa X": ((90, -1), (270, 1), (330, -1), (150, 1), (30, 1), (210, -1)),
}
PX4_AUTOSTART = ((4000, 5000, "Quad X"), (5000, 6000, "Quad +"), (6000, 7000, "Hexa X"))
MAV_TYPES = {2: 4, 13: 6, 14: 8}  # MAVLink's quadrotor, hexarotor, octorotor: rotor count


def driven_outputs(raw: RawLog) -> int:
    """How many motor outputs the autopilot drives in the flight window (flightlog's rule:
    more than DRIVEN_VALUES distinct values; idle and servo outputs sit at a few)."""
    topic = next((t for t in flightlog.COMMAND_FIELDS if (t, 0) in raw.topics), None)
    if topic is None:
        raise ConfigError(
            f"{raw.path}: no motor command topic ({', '.join(flightlog.COMMAND_FIELDS)})"
        )
    columns, base = raw.topics[(topic, 0)], flightlog.COMMAND_FIELDS[topic]
    try:
        start, end = flightlog.flight_window(raw)
    except ConfigError:
        start, end = -math.inf, math.inf
    t = columns["timestamp"] * 1e-6
    inside = (t >= start) & (t <= end)
    count = 0
    for j in range(16):
        values = columns.get(f"{base}[{j}]")
        if values is None:
            break
        v = values[inside]
        count += np.unique(v[np.isfinite(v)]).size > flightlog.DRIVEN_VALUES
    return count


def px4_geometry(raw: RawLog, driven: int) -> Geometry:
    """PX4: CA_ROTORn_PX/PY/KM (control allocation, PX4 >= 1.14) where the log has them, else
    the layout of SYS_AUTOSTART's airframe family, else Quad X when four outputs are driven;
    PWM_MAIN_MIN/MAX (1000/2000 us in hardware or software in the loop, SYS_HITL, where PX4's
    simulated outputs span that range whatever the parameters say); THR_MDL_FAC."""
    p, notes = raw.parameters, []
    count = int(p.get("CA_ROTOR_COUNT", 0))
    if count and all(f"CA_ROTOR{i}_PX" in p and f"CA_ROTOR{i}_PY" in p for i in range(count)):
        rotors = []
        for i in range(count):
            x, y, km = p[f"CA_ROTOR{i}_PX"], p[f"CA_ROTOR{i}_PY"], p.get(f"CA_ROTOR{i}_KM", 0.05)
            angle = math.degrees(math.atan2(y, x)) % 360.0
            rotors.append((round(angle, 3), math.hypot(x, y), 1 if km >= 0 else -1, abs(km)))
        source = f"CA_ROTOR0..{count - 1}_PX/PY/KM"
    else:
        start = p.get("SYS_AUTOSTART")
        layout = next(
            (n for a, b, n in PX4_AUTOSTART if start is not None and a <= start < b), None
        )
        if layout is not None:
            source = f"SYS_AUTOSTART {start:g} ({layout})"
        elif driven == 4 and MAV_TYPES.get(int(p.get("MAV_TYPE", 2))) == 4:
            layout = "Quad X"
            source = "4 driven outputs" + (
                f", MAV_TYPE {p['MAV_TYPE']:g}" if "MAV_TYPE" in p else ""
            )
            notes.append("no airframe parameters: PX4's Quad X motor order assumed")
        else:
            raise ConfigError(
                f"{raw.path}: cannot tell the airframe from the log (SYS_AUTOSTART "
                f"{p.get('SYS_AUTOSTART', 'missing')}, {driven} driven outputs; known: "
                f"{', '.join(PX4_LAYOUTS)}); write its vehicle file (`config`)"
            )
        rotors = [(a, NOMINAL_ARM, s, NOMINAL_K_MU) for a, s in PX4_LAYOUTS[layout]]
        notes.append(
            f"no rotor positions in the log: arm {NOMINAL_ARM} m and k_mu {NOMINAL_K_MU} m "
            "nominal (the inertia found is relative to them)"
        )
    pwm: dict[str, Any] = {"min": PX4_PWM[0], "max": PX4_PWM[1], "from_log": True}
    if p.get("SYS_HITL", 0) >= 1:
        pwm["from_log"] = False
        notes.append("SYS_HITL: simulated outputs, PWM 1000-2000 us (the log's PWM_MAIN_* unused)")
    elif not any(k.startswith(("PWM_MAIN_M", "PWM_M")) for k in p):
        notes.append(
            f"no PWM parameters: PWM {PX4_PWM[0]:g}-{PX4_PWM[1]:g} us assumed (PX4's defaults)"
        )
    fac = p.get("THR_MDL_FAC")
    if fac is None:
        fac = ASSUMED_FAC
        notes.append(f"no THR_MDL_FAC: thrust quadratic in throttle assumed (fac {ASSUMED_FAC:g})")
    log = {
        "motors": list(range(1, len(rotors) + 1)),
        "pwm": pwm,
        "thrust": {"model": "thr_mdl_fac", "fac": float(f"{fac:.6g}")},
    }
    if driven != len(rotors):
        raise ConfigError(
            f"{raw.path}: {source} gives {len(rotors)} rotors, the log drives {driven} motor "
            "outputs; write its vehicle file (`config`)"
        )
    return Geometry(tuple(rotors), log, source, tuple(notes))


def ardupilot_geometry(raw: RawLog, driven: int) -> Geometry:
    """ArduPilot: FRAME_CLASS/FRAME_TYPE through dataflash.frame_rotors (ArduPilot's motor
    order, which the reader's RCOU columns follow), the PWM range from MOT_PWM_MIN/MAX (else
    RC3's) and the `ardupilot` thrust model (MOT_THST_EXPO, MOT_SPIN_MIN/MAX), all read from
    the log by flightlog."""
    from quadcap import dataflash  # pymavlink's reader: loaded for ArduPilot logs only

    p = raw.parameters
    frame = (int(p.get("FRAME_CLASS", 1)), int(p.get("FRAME_TYPE", 1)))
    angles = dataflash.frame_rotors(*frame, where=f"{raw.path}: ")
    rotors = tuple((float(a), NOMINAL_ARM, int(s), NOMINAL_K_MU) for a, s in angles)
    log = {
        "motors": list(range(1, len(rotors) + 1)),
        "pwm": {"min": PX4_PWM[0], "max": PX4_PWM[1], "from_log": True},
        "thrust": {"model": "ardupilot"},
    }
    notes = [
        f"no rotor positions in the log: arm {NOMINAL_ARM} m and k_mu {NOMINAL_K_MU} m "
        "nominal (the inertia found is relative to them)"
    ]
    if driven != len(rotors):
        raise ConfigError(
            f"{raw.path}: {dataflash.frame_name(*frame)} has {len(rotors)} rotors, the log "
            f"drives {driven} motor outputs; write its vehicle file (`config`)"
        )
    source = f"FRAME_CLASS {frame[0]}, FRAME_TYPE {frame[1]} ({dataflash.frame_name(*frame)})"
    return Geometry(rotors, log, source, tuple(notes))


AUTOPILOTS: dict[str, Callable[[RawLog, int], Geometry]] = {
    "px4": px4_geometry,
    "ardupilot": ardupilot_geometry,
}


# ---------------------------------------------------------------- identification


@dataclass
class Identified:
    """A vehicle found in a log: the config mapping (`document`), its validated Config, and
    what was found and assumed."""

    document: dict[str, Any]
    config: Config
    geometry: Geometry
    thrust_scale: dict[str, Any]
    inertia: list[dict[str, Any]] = field(default_factory=list)  # per axis, see inertia_ratios

    def summary(self) -> dict[str, Any]:
        """What a replay's summary says of the vehicle it identified."""
        return {
            "source": "identified from the log",
            "geometry": self.geometry.source,
            "mass": NOMINAL_MASS,
            "f_max": self.document["airframe"]["rotor_defaults"]["f_max"],
            "inertia": self.inertia,
            "assumed": list(self.geometry.notes),
        }

    def yaml_text(self) -> str:
        """The config as YAML with a header saying where each part came from."""
        lines = [f"# The vehicle of {self.config.source} (quadcap identify)", ""]
        lines += [
            f"# geometry: {self.geometry.source}",
            f"# mass: nominal {NOMINAL_MASS:g} kg; thrust and inertia are relative to it",
            f"# f_max: the first hover's thrust scale ({self.thrust_scale.get('source')}"
            + (
                f" {self.thrust_scale['window'][0]:.1f}-{self.thrust_scale['window'][1]:.1f} s)"
                if "window" in self.thrust_scale
                else ")"
            ),
        ]
        for a in self.inertia:
            lines.append(
                f"# J_{a['axis']}: {a['source']}, {a['ratio']:.4g} {a['unit']} J/(m lever) "
                f"+- {a['std']:.2g} (R^2 {a['r2']:.2f}, delay {a['delay'] * 1e3:.0f} ms, "
                f"lag {a['lag'] * 1e3:.0f} ms)"
            )
        lines += [f"# assumed: {n}" for n in self.geometry.notes]
        body = yaml.safe_dump(self.document, sort_keys=False, default_flow_style=None)
        return "\n".join(lines) + "\n" + body


def _document(
    name: str, geometry: Geometry, f_max: float, inertia: tuple[float, float, float]
) -> dict[str, Any]:
    rotors = [
        {"angle": a, "arm": round(r, 6), "spin": s, "k_mu": round(k, 6)}
        for a, r, s, k in geometry.rotors
    ]
    hover = NOMINAL_MASS * GRAVITY / len(rotors)
    airframe = {
        "name": name,
        "mass": NOMINAL_MASS,
        "gravity": GRAVITY,
        "inertia": [float(f"{j:.5g}") for j in inertia],
        "rotor_defaults": {"f_min": 0.0, "f_max": float(f"{f_max:.5g}")},
        "rotors": rotors,
    }
    bf = np.array(
        [
            [1.0, -r * math.sin(math.radians(a)), r * math.cos(math.radians(a)), s * k]
            for a, r, s, k in geometry.rotors
        ]
    ).T
    # a rotor's hover thrust lost within a second at one sigma (method.md §9.5)
    r_d = hover**2 * np.einsum("ij,ij->i", bf, bf)
    estimator = {**DEFAULTS["estimator"], "R_d": [float(f"{v:.4g}") for v in r_d]}
    return {
        "airframe": airframe,
        "log": geometry.log,
        "controller": DEFAULTS["controller"],
        "estimator": estimator,
        "assessment": {
            **DEFAULTS["assessment"],
            "N": replay_steps(len(geometry.rotors)),
            "epsilon_trials": {
                **DEFAULTS["assessment"]["epsilon_trials"],
                "steps": replay_steps(len(geometry.rotors)),  # epsilon's ball: the same rho_T
            },
        },
    }


def _thrust_per_fmax(raw: RawLog, geometry: Geometry) -> flightlog.FlightLog:
    """The log aligned with every rotor's f_max 1 N (the thr_mdl_fac and ardupilot curves scale
    with f_max, so the thrust at any f_max is this times it)."""
    settings = parse_log(geometry.log, len(geometry.rotors))
    return flightlog.align(raw, settings, np.ones(len(geometry.rotors)))


def thrust_scale(flight: flightlog.FlightLog, rule: EventRule) -> tuple[float, dict[str, Any]]:
    """f_max (N at the nominal mass) such that the first hover's commands carry the weight: a
    first guess from the median lift of the window's level rows (so that the ground and free-fall
    tests see the right weight), then diagnosis.hover_thrust_scale."""
    x, f, weight = flight.x, flight.f, NOMINAL_MASS * GRAVITY
    level = (np.abs(x[:, 7]) < 0.5) & (np.abs(x[:, 0]) < 0.2) & (np.abs(x[:, 1]) < 0.2)
    lift = diagnosis.lift(x[level], f[level])
    lift = lift[lift > 0]
    if lift.size == 0:
        raise ConfigError(f"{flight.identity['file']}: no level flight to find the thrust scale")
    guess = weight / float(np.median(lift))
    stretches = diagnosis.outside_hover_model(
        flight.time, x, f * guess, NOMINAL_MASS, GRAVITY, rule
    )
    valid = diagnosis.assessable(len(flight.time), stretches)
    calibration = diagnosis.hover_thrust_scale(
        flight.time, x, f * guess, NOMINAL_MASS, GRAVITY, valid, rule
    )
    return guess * calibration["scale"], calibration


def _band_pass(values: np.ndarray, dt: float, band: tuple[float, float]) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt  # slow import: only when identifying

    sos = butter(2, band, "bandpass", fs=1.0 / dt, output="sos")
    return sosfiltfilt(sos, values, axis=0)


def _lagged(values: np.ndarray, dt: float, lag: float) -> np.ndarray:
    """A first-order lag of time constant `lag` s (starting at the first value)."""
    if lag <= 0:
        return values
    from scipy.signal import lfilter

    a = math.exp(-dt / lag)
    return lfilter([1 - a], [1, -a], values - values[0], axis=0) + values[0]


def inertia_ratios(
    flight: flightlog.FlightLog,
    f: np.ndarray,
    bf: np.ndarray,
    valid: np.ndarray,
    command_rate: float,
) -> list[dict[str, Any]]:
    """Per axis (x, y, z) the inertia J (kg m^2 at the nominal mass, for B_f's lever) from
    J p' = L: least squares of the band-passed angular acceleration (the rates' derivative)
    on the band-passed moment B_f f the commands make, delayed (pure delay and first-order
    lag, the pair of best fit), over the assessable rows whose commanded moment stays near
    the flight's (a fault's persistent moment, which the autopilot holds against the lost
    thrust, is left out). Its standard error counts the band's independent samples
    (2 x bandwidth per second). Where it is not informative (relative error above INFORMATIVE),
    J falls back on DEFAULT_RATIO m lever."""
    dt = flight.dt
    high = min(BAND[1], 0.4 * command_rate, 0.4 / dt)
    band = (min(BAND[0], high / 2), high)
    u = f @ bf.T
    lever = [np.abs(bf[1]).max(), np.abs(bf[2]).max(), np.abs(bf[3]).max()]
    width = max(1, int(round(1.0 / dt)))
    out = []
    for axis in range(3):
        moment = u[:, 1 + axis]
        # rows whose 1 s mean moment is within 5 MAD of the flight's: no held fault moment
        mean = np.convolve(np.nan_to_num(moment), np.ones(width) / width, mode="same")
        centre = np.median(mean[valid])
        spread = np.median(np.abs(mean[valid] - centre)) + 1e-12
        rows = valid & (np.abs(mean - centre) < 5 * spread)
        pad = max(30, int(round(2.0 / (band[0] * dt))))
        segments = [(a, b) for a, b in diagnosis.runs(rows) if b - a > pad]
        # band-passed once: the acceleration per segment, the moment per lag; delays shift them
        accel = [
            _band_pass(np.gradient(flight.x[a:b, 4 + axis], dt), dt, band) for a, b in segments
        ]
        best: dict[str, Any] | None = None
        for lag in LAGS:
            lagged = [_band_pass(_lagged(moment[a:b], dt, lag), dt, band) for a, b in segments]
            for delay in DELAYS:
                shift = int(round(delay / dt))
                if not segments:
                    break
                y = np.concatenate([v[shift:] for v in accel])
                x = np.concatenate([v[: len(v) - shift] for v in lagged])
                if not x @ x > 0 or not y @ y > 0:
                    continue
                columns = [x]
                if axis == 2:  # the rotors' own acceleration reacts on yaw: d/dt of the moment
                    columns.append(
                        np.concatenate([np.gradient(v[: len(v) - shift], dt) for v in lagged])
                    )
                design = np.column_stack(columns)
                gram = design.T @ design
                coef = np.linalg.solve(gram, design.T @ y)
                k = float(coef[0])  # 1 / J
                residual = y - design @ coef
                r2 = 1.0 - float(residual @ residual / (y @ y))
                if best is None or r2 > best["r2"]:
                    independent = max(2.0, 2 * (band[1] - band[0]) * len(y) * dt)
                    variance = (
                        residual @ residual / (len(y) - len(coef)) * np.linalg.inv(gram)[0, 0]
                    )
                    std_k = math.sqrt(variance * len(y) / independent)
                    best = {"k": k, "std_k": std_k, "r2": r2, "delay": float(delay), "lag": lag}
        default = DEFAULT_RATIO[axis] * NOMINAL_MASS * lever[axis]
        if best is not None and best["k"] > 0 and best["std_k"] / best["k"] < INFORMATIVE:
            j, std = 1.0 / best["k"], best["std_k"] / best["k"] ** 2
            source = "identified"
        else:
            j, std = default, math.inf
            source = "default (the rates do not tell it)"
        best = best or {"r2": 0.0, "delay": 0.0, "lag": 0.0}
        out.append(
            {
                "axis": "xyz"[axis],
                "J": j,
                "std_J": std,
                # J / (m lever): the ratio the log can tell, whatever the nominal mass and arm
                "ratio": j / (NOMINAL_MASS * lever[axis]),
                "std": std / (NOMINAL_MASS * lever[axis]),
                "unit": "m",
                "r2": best["r2"],
                "delay": best["delay"],
                "lag": best["lag"],
                "source": source,
            }
        )
    return out


def command_rate(raw: RawLog) -> float:
    """The motor command topic's median rate, Hz."""
    topic = next(t for t in flightlog.COMMAND_FIELDS if (t, 0) in raw.topics)
    t = np.unique(raw.topics[(topic, 0)]["timestamp"]) * 1e-6
    return float(1.0 / np.median(np.diff(t))) if len(t) > 1 else 1.0


def identify(
    path: str | Path, rule: EventRule | None = None, raw: RawLog | None = None
) -> Identified:
    """The vehicle of one log (a `.ulg` file, a ulog2csv folder, or a log of another autopilot
    in AUTOPILOTS) as a config a replay can run with; `raw`: the log already read."""
    rule = rule or EventRule()
    raw = flightlog.read_raw(path) if raw is None else raw
    autopilot = str(raw.identity.get("autopilot", "px4"))
    if autopilot not in AUTOPILOTS:
        raise ConfigError(f"{raw.path}: no vehicle rule for {autopilot} logs (`config`)")
    geometry = AUTOPILOTS[autopilot](raw, driven_outputs(raw))
    flight = _thrust_per_fmax(raw, geometry)
    f_max, calibration = thrust_scale(flight, rule)
    f = flight.f * f_max
    stretches = diagnosis.outside_hover_model(flight.time, flight.x, f, NOMINAL_MASS, GRAVITY, rule)
    valid = diagnosis.assessable(len(flight.time), stretches)
    name = Path(path).stem if Path(path).suffix else Path(path).name
    trial = _document(name, geometry, f_max, (1.0, 1.0, 1.0))
    bf = parse_config(trial).airframe.B_f
    inertia = inertia_ratios(flight, f, bf, valid, command_rate(raw))
    document = _document(name, geometry, f_max, tuple(a["J"] for a in inertia))  # type: ignore[arg-type]
    config = parse_config(document, source=str(path))
    return Identified(document, config, geometry, calibration, inertia)


def config_for(path: str | Path) -> Config:
    """The config of a replay without one: the vehicle identified from the log."""
    return identify(path).config


# ---------------------------------------------------------------- a config against its log


def disagreement(summary: dict[str, Any]) -> str | None:
    """One line when a replay's config disagrees with its log: the first hover's thrust scale
    outside SCALE_AGREES (the config's curve gives that much too little or too much thrust for
    the weight), with the throttle the log hovers at and the one the config's curve needs."""
    scale = summary.get("thrust_scale", {})
    value = scale.get("scale")
    if value is None or "window" not in scale or SCALE_AGREES[0] <= value <= SCALE_AGREES[1]:
        return None
    hover = scale.get("hover_throttle")
    model = scale.get("model_throttle")
    throttle = (
        f"; the log hovers at throttle {hover:.3f}, the config's curve at {model:.3f}"
        if hover is not None and model is not None
        else ""
    )
    return (
        f"{summary['log']['file']}: the config disagrees with the log: thrust scale "
        f"{value:.3f} at the first hover (expected {SCALE_AGREES[0]}-{SCALE_AGREES[1]}){throttle}; "
        "check the airframe's mass and f_max and log.thrust, or replay without a config to "
        "identify the vehicle"
    )
