"""Synthetic PX4 logs with known truth that look like the shared real log's healthy stretches
(../shared/data/px4-quadx-rotor-faults), not like a clean hover: its topic rates, its noise,
its 8 Hz roll/pitch oscillation, motors pinned at full throttle, a climb.

What the real log is, as `measure(REAL_LOG)` finds it (re-measure with
`python tests/realistic_log.py`):

- Topic rates (samples over span): vehicle_attitude 20.0 Hz, vehicle_angular_velocity 50.0 Hz,
  vehicle_local_position 10.0 Hz, actuator_outputs 10.0 Hz, vehicle_land_detected 1.0 Hz.
- Healthy stretches, chosen from the log alone (its injection record is not ours to use):
  3 s blocks of the flight window, 5 s clear of take-off and landing, whose four mean PWMs
  lie within 25 us of each other with no output at or beyond 1050 / 1950 us (a weak rotor
  shows as one motor commanded higher than the others). 42 of 71 blocks pass.
- Noise: in each block, the residual of a centred quadratic Savitzky-Golay fit over 0.5 s at
  the topic's own rate, its RMS divided by sqrt(1 - h0) (h0 the fit's centre weight, the part
  of white noise the fit follows), pooled over the blocks. Roll, pitch, yaw 0.0026, 0.0021,
  0.0010 rad; p, q, r 0.107, 0.090, 0.041 rad/s; h 0.0054 m; v_h 0.0057 m/s.
- The roll and pitch rates are not white: their spectrum (Welch, 64 samples, in the blocks)
  peaks at 7.8 Hz, where the vehicle oscillates (an attitude-loop limit cycle; the attitude
  residual is that oscillation over 2 pi 7.8 Hz), over a white floor of about 6e-5
  (rad/s)^2/Hz (0.04 rad/s at 50 Hz). Yaw rate is white.
- Unexplained acceleration: on the replay's clock, the change of p, q, r, v_h over 0.1 s minus
  what the logged thrust commands explain (B_f f through the rigid body, the commands held),
  per block less its mean (a constant trim or thrust-scale error is no noise), RMS over the
  blocks: 7.2, 5.7, 0.49 rad/s^2 and 0.077 m/s^2. The yaw and vertical figures are what the
  measurement noise alone gives over 0.1 s (sqrt 2 sigma / 0.1 s), so their process density
  is small; roll and pitch are the oscillation, seen through commands logged at 10 Hz.

How the synthetic logs get there: the px4-quadx hover scenario (`quadcap.scenario.simulate`)
with its process noise replaced (`simulate(noise=...)`) by white noise of PROCESS_DENSITY plus
a narrow-band 7.8 Hz disturbance on p and q (OSCILLATION), so the truth oscillates as the real
vehicle does and its controller answers it; `synthetic_log.write_log` then samples it at the
real rates (LOG_RATES) and adds LOG_NOISE, the white part of the measured noise. The test
test_validation.py::test_synthetic_hover_measures_like_the_real_log holds `measure` of a
synthetic hover within a factor of two of the real figures, channel by channel.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from quadcap import flightlog
from quadcap.config import Config, parse_config
from quadcap.scenario import Run, simulate
from quadcap.schema import packaged_config, read_yaml
from scipy import signal
from synthetic_log import BOOT_OFFSET, LogPlan, write_log

SHARED = Path(__file__).resolve().parents[1].parent / "shared/data"
REAL_LOG = SHARED / "px4-quadx-rotor-faults"

# ---------------------------------------------------------------- measuring a log

RATE_TOPICS = (
    "vehicle_attitude",
    "vehicle_angular_velocity",
    "vehicle_local_position",
    "actuator_outputs",
    "vehicle_land_detected",
)
BLOCK = 3.0  # s, healthy-stretch block
CLEAR = 5.0  # s kept clear of take-off and landing
BALANCE = 25.0  # us, greatest spread of the four mean PWMs of a healthy block
PWM_LIMITS = (1050.0, 1950.0)  # us, a block with an output at or beyond these is not healthy
NOISE_WINDOW = 0.5  # s, Savitzky-Golay window of the noise residual
ACCEL_STEP = 0.1  # s, interval of the unexplained acceleration


def topic_rates(raw: flightlog.RawLog) -> dict[str, float]:
    """Hz of each topic of RATE_TOPICS: samples minus one over the span of their stamps."""
    rates = {}
    for name in RATE_TOPICS:
        t = raw.topics[(name, 0)]["timestamp"] * 1e-6
        rates[name] = float((len(t) - 1) / (t[-1] - t[0]))
    return rates


def healthy_blocks(raw: flightlog.RawLog) -> list[tuple[float, float]]:
    """The blocks of the flight window whose motors the log itself shows balanced (above)."""
    out = raw.topics[("actuator_outputs", 0)]
    t = out["timestamp"] * 1e-6
    pwm = np.column_stack([out[f"output[{i}]"] for i in range(4)])
    start, end = flightlog.flight_window(raw)
    end = min(end, t[-1])
    blocks = []
    for a in np.arange(start + CLEAR, end - CLEAR - BLOCK, BLOCK):
        inside = (t >= a) & (t < a + BLOCK)
        mean = pwm[inside].mean(axis=0)
        if (
            np.ptp(mean) <= BALANCE
            and pwm[inside].min() > PWM_LIMITS[0]
            and pwm[inside].max() < PWM_LIMITS[1]
        ):
            blocks.append((float(a), float(a + BLOCK)))
    return blocks


def residual_rms(t: np.ndarray, y: np.ndarray, blocks: list[tuple[float, float]]) -> np.ndarray:
    """White-noise-equivalent RMS per column of y (method in the module docstring)."""
    parts = []
    for a, b in blocks:
        inside = (t >= a) & (t < b)
        ti, yi = t[inside], y[inside]
        width = int(round(NOISE_WINDOW * (len(ti) - 1) / (ti[-1] - ti[0]))) | 1
        h0 = signal.savgol_coeffs(width, 2)[width // 2]
        residual = yi - signal.savgol_filter(yi, width, 2, axis=0)
        parts.append(residual / np.sqrt(1.0 - h0))
    return np.sqrt(np.mean(np.concatenate(parts) ** 2, axis=0))


def unexplained_acceleration(
    flight: flightlog.FlightLog, config: Config, blocks: list[tuple[float, float]]
) -> np.ndarray:
    """RMS over the blocks of [p, q, r, v_h]' less what the commands explain (docstring)."""
    af = config.airframe
    jx, jy, jz = af.inertia
    u = flight.f @ af.B_f.T
    phi, theta, p, q, r = (flight.x[:, i] for i in (0, 1, 4, 5, 6))
    model = np.column_stack(
        [
            (u[:, 1] - (jz - jy) * q * r) / jx,
            (u[:, 2] - (jx - jz) * p * r) / jy,
            (u[:, 3] - (jy - jx) * p * q) / jz,
            u[:, 0] * np.cos(phi) * np.cos(theta) / af.mass - af.gravity,
        ]
    )
    rates = flight.x[:, 4:8]
    n = int(round(ACCEL_STEP / flight.dt))
    parts = []
    for a, b in blocks:
        inside = (flight.time >= a) & (flight.time < b)
        w, acc = rates[inside], model[inside]
        explained = np.concatenate([np.zeros((1, 4)), np.cumsum(acc * flight.dt, axis=0)])
        e = (w[n:] - w[:-n] - (explained[n : len(w)] - explained[: len(w) - n])) / ACCEL_STEP
        parts.append(e - e.mean(axis=0))
    return np.sqrt(np.mean(np.concatenate(parts) ** 2, axis=0))


def oscillation_peak(raw: flightlog.RawLog, blocks: list[tuple[float, float]]) -> float:
    """Hz of the largest peak of the roll-rate spectrum (Welch, 64 samples) in the blocks."""
    t, w = flightlog.body_rates(raw, "vehicle_angular_velocity")
    rate = (len(t) - 1) / (t[-1] - t[0])
    spectra = []
    for a, b in blocks:
        inside = (t >= a) & (t < b)
        freq, power = signal.welch(w[inside, 0] - w[inside, 0].mean(), fs=rate, nperseg=64)
        spectra.append(power)
    above = freq > 1.0  # the manoeuvres below
    return float(freq[above][np.argmax(np.mean(spectra, axis=0)[above])])


def measure(path: str | Path = REAL_LOG, config: Config | None = None) -> dict[str, Any]:
    """Every figure of the module docstring for the log at `path` (real or synthetic)."""
    config = config or px4_quadx()
    raw = flightlog.read_raw(path)
    blocks = healthy_blocks(raw)
    t_att, angles = flightlog.attitude(raw)
    t_rate, rates = flightlog.body_rates(raw, "vehicle_angular_velocity")
    t_v, hv = flightlog.vertical(raw)
    flight = flightlog.align(raw, config.log, config.airframe.f_max)
    return {
        "rates_hz": topic_rates(raw),
        "healthy_blocks": len(blocks),
        "noise": {
            "angle": residual_rms(t_att, angles, blocks).tolist(),
            "rate": residual_rms(t_rate, rates, blocks).tolist(),
            "h": float(residual_rms(t_v, hv[:, :1], blocks)[0]),
            "v_h": float(residual_rms(t_v, hv[:, 1:], blocks)[0]),
        },
        "oscillation_hz": oscillation_peak(raw, blocks),
        "unexplained_acceleration": unexplained_acceleration(flight, config, blocks).tolist(),
    }


# ---------------------------------------------------------------- writing logs like it

LOG_RATES = {
    "vehicle_attitude": 20.0,
    "vehicle_angular_velocity": 50.0,
    "vehicle_local_position": 10.0,
    "commands": 10.0,
    "vehicle_land_detected": 1.0,
}
# The white part of the measured noise: attitude less the oscillation's share, the rate
# spectrum's floor (p, q; r is white), h and v_h as measured.
LOG_NOISE = {"angle": 0.0015, "rate": 0.04, "h": 0.005, "v_h": 0.006}
# (rad/s)^2/s on p, q, r; (m/s)^2/s on v_h. Roll and pitch: a compromise. The real log's
# roll/pitch unexplained acceleration (7.2, 5.7 rad/s^2) would need about 4 (rad/s)^2/s of
# white density, which doubles the rates' residual (0.22 rad/s); 0.7 gives 4.6, 3.7 rad/s^2
# with p, q residuals of 0.13 rad/s.
PROCESS_DENSITY = [0.7, 0.7, 0.01, 0.001]
OSCILLATION = {"hz": 7.8, "q": 5.0, "rms": [0.095, 0.08]}  # rad/s on p, q of the truth


def px4_quadx_data() -> dict[str, Any]:
    return read_yaml(packaged_config("px4-quadx"))


def px4_quadx() -> Config:
    return parse_config(px4_quadx_data())


def realistic_noise(config: Config, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(process, measurement) for `simulate(noise=...)`: per-step increments of p, q, r, v_h
    (white of PROCESS_DENSITY plus the OSCILLATION band on p, q) and the scenario's own
    measurement errors."""
    rng = np.random.default_rng(seed)
    steps, dt = config.sim.steps, config.sim.dt
    process = rng.normal(0.0, 1.0, (steps, 4)) * np.sqrt(np.array(PROCESS_DENSITY) * dt)
    b, a = signal.iirpeak(OSCILLATION["hz"], OSCILLATION["q"], fs=1.0 / dt)
    for j, rms in enumerate(OSCILLATION["rms"]):
        band = signal.lfilter(b, a, rng.normal(0.0, 1.0, steps + 2000))[2000:]  # settled
        band *= rms / np.std(band)
        process[:, j] += np.diff(band, prepend=0.0)
    sd = np.sqrt(config.truth_noise.measurement_variance)
    measurement = rng.normal(0.0, 1.0, (steps, 8)) * sd
    return process, measurement


# ---------------------------------------------------------------- the cases


@dataclass(frozen=True)
class TrueFault:
    """One rotor's fault in s of the log clock; level the k it drops to, end None: never
    recovered (or the vehicle was lost first)."""

    rotor: int  # 1-based
    onset: float
    end: float | None
    level_low: float
    level_high: float


@dataclass
class Case:
    name: str
    faults: list[dict[str, Any]] = field(default_factory=list)  # config `faults`, sim time
    duration: float = 16.0
    start_h: float = 10.0  # m; below the reference h 10: a climb
    seed: int = 0  # simulation and its noise
    log_seed: int = 0  # sampling, jitter and measurement noise of the log
    slow: bool = False

    def config_data(self) -> dict[str, Any]:
        data = px4_quadx_data()
        data["faults"] = self.faults
        data["sim"]["duration"] = self.duration
        data["sim"]["initial_state"] = {**data["sim"]["initial_state"], "h": self.start_h}
        data["truth_noise"] = {**data.get("truth_noise", {}), "process_density": PROCESS_DENSITY}
        return data


def _step(rotor: int, at: float, level: float, back: float | None) -> dict[str, Any]:
    points = [[0.0, 1.0], [at, 1.0], [at, level]]
    if back is not None:
        points += [[back, level], [back, 1.0]]
    return {"rotor": rotor, "points": points}


CASES = [
    Case("hover", [], duration=20.0, seed=11, log_seed=21),
    Case("climb", [], duration=16.0, start_h=5.0, seed=12, log_seed=22),  # 4.7 m/s peak
    # From the ground the PD climbs at 9 m/s with every motor pinned for 0.3 s.
    Case("climb-from-ground", [], duration=16.0, start_h=0.0, seed=19, log_seed=29, slow=True),
    Case("step-0.7-r2", [_step(2, 6.0, 0.7, 12.0)], seed=13, log_seed=23),
    Case("step-0.5-r3", [_step(3, 6.0, 0.5, 12.0)], seed=14, log_seed=24),
    # 0.35 pins motor 4 at full throttle for about 0.5 s and the PD holds on; at 0.3 it cannot
    # (the scenario rolls past its attitude limit within 1.1 s): that one is a loss of control.
    Case("step-0.35-r4-saturating", [_step(4, 6.0, 0.35, 12.0)], seed=15, log_seed=25),
    Case("step-0.3-r4-lost", [_step(4, 6.0, 0.3, 12.0)], seed=16, log_seed=26, slow=True),
    Case("loss-r1", [_step(1, 6.0, 0.0, None)], seed=17, log_seed=27),
    Case(
        "overlap-r1-r3",
        [_step(1, 5.0, 0.7, 13.0), _step(3, 9.0, 0.6, 15.0)],
        duration=18.0,
        seed=18,
        log_seed=28,
        slow=True,
    ),
]


@dataclass
class SyntheticLog:
    case: Case
    config: Config
    run: Run
    ulg: Path
    csv: Path

    def truth(self) -> list[TrueFault]:
        """The case's faults on the log clock; a fault the vehicle did not live to recover
        from ends with the run."""
        crash = self.run.summary.get("crash_time")
        faults = []
        for f in self.case.faults:
            (_, _), (at, _), (_, level), *rest = f["points"]
            back = rest[1][0] if rest else None
            if crash is not None and back is not None and back >= crash:
                back = None
            end = None if back is None else BOOT_OFFSET + back
            faults.append(TrueFault(f["rotor"], BOOT_OFFSET + at, end, level, level))
        return faults

    def true_k(self, time: np.ndarray) -> np.ndarray:
        """k of every rotor at `time` (s of the log clock), held past the run's end."""
        t_sim = np.asarray(self.run.result.time)
        k = np.asarray(self.run.result.k)
        t = np.asarray(time) - BOOT_OFFSET
        idx = np.clip(np.searchsorted(t_sim, t, side="right") - 1, 0, len(t_sim) - 1)
        return k[idx]


def write_case(case: Case, directory: Path) -> SyntheticLog:
    """Simulates a case and writes its log (.ulg and ulog2csv folder) into `directory`."""
    config = parse_config(case.config_data())
    run = simulate(config, seed=case.seed, noise=realistic_noise(config, case.seed))
    plan = LogPlan(rates=dict(LOG_RATES), noise=dict(LOG_NOISE), seed=case.log_seed)
    ulg, csv = write_log(run, plan, directory / case.name, name=case.name.replace("-", "_"))
    return SyntheticLog(case, config, run, ulg, csv)


if __name__ == "__main__":
    import json

    print(json.dumps(measure(), indent=2))
