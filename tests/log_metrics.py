"""How well a replay diagnoses a log whose truth is known: the metrics and goals shared by
tests/test_validation.py and benchmarks/validate_logs.py (which imports this from the tests
folder), and the truth of the labelled RflyMAD logs.

A replay here is `quadcap.replay.replay(...)`'s ReplayRun; its summary names the estimate
("smoothed" or "causal") its events come from, and that estimate's k is the one scored.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from quadcap.formats import replay as fmt
from realistic_log import SHARED, TrueFault

RFLYMAD = SHARED / "rflymad-hil-motor-failure"
# Its README's table: file, e (motor 1's PWM factor), motor-1 PWM jump (s, log clock). The
# fault time is the PWM jump; k = 0 for e <= 0.5, at most 0.11 for e = 0.6.
RFLYMAD_CASES = (
    ("TestCase_1_2000000000.ulg", 0.0, 58.060),
    ("TestCase_2_2000000001.ulg", 0.1, 54.289),
    ("TestCase_3_2000000002.ulg", 0.2, 54.386),
    ("TestCase_4_2000000003.ulg", 0.3, 54.363),
    ("TestCase_5_2000000004.ulg", 0.4, 54.099),
    ("TestCase_6_2000000005.ulg", 0.5, 54.501),
    ("TestCase_7_2000000006.ulg", 0.6, 54.604),
)

EARLY = 0.1  # s: an event this much before the fault time still counts as its detection
# (RflyMAD records the fault every 0.1 s and the PWM jump follows it; a smoother sees ahead)
SETTLE = 1.0  # s after the start of the assessed window left out of the k error
# Goals.
RFLYMAD_WITHIN = 0.3  # s, detection delay of motor 1
SYNTHETIC_WITHIN = 0.5  # s
LEVEL_WITHIN = 0.1  # |event health - true level|, synthetic
RATIO_GOAL = 0.5  # smoothed k error / causal k error, synthetic
FAST_K = 0.2  # RflyMAD: k_1 at or below this ...
FAST_WITHIN = 1.0  # s ... within this of the fault


def rflymad_truth(e: float, pwm_jump: float) -> list[TrueFault]:
    return [TrueFault(1, pwm_jump, None, 0.0, 0.0 if e <= 0.5 else 0.11)]


def estimate_k(run: Any) -> np.ndarray:
    """The k of the estimate the run's events come from."""
    smoothed = run.summary["estimate"] == "smoothed"
    return np.asarray(run.arrays[fmt.SMOOTHED_K if smoothed else fmt.ESTIMATE_K])


def control_lost_time(run: Any) -> float:
    lost = run.summary.get("control_lost")
    return math.inf if lost is None else float(lost["time"])


def level_error(health: float, fault: TrueFault) -> float:
    """Event health less the true level (0 inside a level interval)."""
    return health - min(max(health, fault.level_low), fault.level_high)


def score(
    name: str,
    run: Any,
    faults: list[TrueFault] | None,
    true_k: np.ndarray | None = None,
) -> dict[str, Any]:
    """One row: the metrics of a replay against its truth (faults None: no truth, events
    only; [] a healthy log). true_k: k of every rotor at run.time, for the RMS k error."""
    time, k = run.time, estimate_k(run)
    events = run.summary["events"]
    lost = control_lost_time(run)
    row: dict[str, Any] = {
        "log": name,
        "estimate": run.summary["estimate"],
        "events": [
            {key: e.get(key) for key in ("rotor", "onset", "end", "ended", "health")}
            for e in events
        ],
        "control_lost": run.summary.get("control_lost"),
    }
    if faults is None:
        return row
    faulty = {f.rotor for f in faults}
    healthy = [i for i in range(k.shape[1]) if i + 1 not in faulty]
    first = min((f.onset for f in faults), default=math.inf)
    detections = []
    for f in faults:
        hits = [e for e in events if e["rotor"] == f.rotor and e["onset"] >= f.onset - EARLY]
        hit = hits[0] if hits else None
        detections.append(
            {
                "rotor": f.rotor,
                "delay": None if hit is None else hit["onset"] - f.onset,
                "level_error": None if hit is None else level_error(hit["health"], f),
            }
        )
    on_healthy = [e for e in events if e["rotor"] - 1 in healthy]
    early = [e for e in events if e["onset"] < first - EARLY]
    false_alarms = {id(e): e for e in on_healthy + early}
    before = (time < lost) & np.all(np.isfinite(k), axis=1)
    kh = k[before][:, healthy]
    row.update(
        {
            "detections": detections,
            "isolated": all(d["delay"] is not None for d in detections)
            and not any(e["onset"] < lost for e in on_healthy),
            "false_alarms": len(false_alarms),
            "healthy_events": len(on_healthy),
            "early_events": len(early),
            "healthy_scatter": float(np.sqrt(np.mean((1 - kh) ** 2))) if kh.size else None,
            "worst_false_alarm": float(1 - kh.min()) if kh.size else None,
        }
    )
    if true_k is not None:
        keep = before & (time >= time[0] + SETTLE)
        err = k[keep] - true_k[keep]
        row["k_rms"] = float(np.sqrt(np.mean(err**2))) if err.size else None
    if faults and faults[0].level_high <= 0.11:  # a lost motor (RflyMAD): how soon k_1 is low
        f = faults[0]
        window = (time >= f.onset) & (time <= f.onset + FAST_WITHIN)
        low = np.flatnonzero(window & (k[:, f.rotor - 1] <= FAST_K))
        row["k_low_after"] = float(time[low[0]] - f.onset) if low.size else None
    return row


def rflymad_goal(row: dict[str, Any]) -> bool:
    """Motor 1 named within RFLYMAD_WITHIN s, no healthy-rotor event, none before the fault."""
    delay = row["detections"][0]["delay"]
    return (
        delay is not None
        and delay <= RFLYMAD_WITHIN
        and row["healthy_events"] == 0
        and row["early_events"] == 0
    )


def synthetic_goal(row: dict[str, Any]) -> bool:
    """Every fault on the right rotor within SYNTHETIC_WITHIN s, its level within
    LEVEL_WITHIN, no false alarm (a healthy log: no event at all)."""
    return row["false_alarms"] == 0 and all(
        d["delay"] is not None
        and d["delay"] <= SYNTHETIC_WITHIN
        and abs(d["level_error"]) <= LEVEL_WITHIN
        for d in row["detections"]
    )


def error_ratio(smoothed: dict[str, Any], causal: dict[str, Any]) -> float | None:
    if smoothed.get("k_rms") is None or not causal.get("k_rms"):
        return None
    return smoothed["k_rms"] / causal["k_rms"]


def rflymad_logs() -> list[tuple[str, Path, list[TrueFault]]]:
    return [(name, RFLYMAD / name, rflymad_truth(e, jump)) for name, e, jump in RFLYMAD_CASES]


# ---------------------------------------------------------------- ArduPilot SITL flights

ARDUPILOT = SHARED / "ardupilot-sitl-motor-failure"
ARDUPILOT_WITHIN = 0.3  # s, each labelled motor's first event against its label
_ROW = (
    r"^\| (?P<file>\S+\.bin) \| \S+ \| (?P<motors>[\d ]+) \| (?P<held>[\d. -]+) \| "
    r"(?P<off>[\d. ]+) \| (?P<strike>[\w. ]+) \| (?P<loss>[\d.-]+) \|"
)


def ardupilot_labels() -> dict[str, dict[str, Any]]:
    """The data set README's table: per file the motors taken away, each one's label (the
    first of 'output held at 1500' and 'output 1000'), the first ground strike (None: none
    logged) and ArduCopter's first 'Potential Thrust Loss' (None: never)."""
    import re

    out = {}
    for line in (ARDUPILOT / "README.md").read_text().splitlines():
        m = re.match(_ROW, line)
        if not m:
            continue
        motors = [int(v) for v in m["motors"].split()]
        held = [None if v == "-" else float(v) for v in m["held"].split()]
        off = [float(v) for v in m["off"].split()]
        out[m["file"]] = {
            "motors": motors,
            "label": {
                r: min(v for v in (h, o) if v is not None)
                for r, h, o in zip(motors, held, off, strict=True)
            },
            "strike": None if "none" in m["strike"] else float(m["strike"]),
            "thrust_loss": None if m["loss"] == "-" else float(m["loss"]),
        }
    return out


def score_ardupilot(name: str, run: Any, label: dict[str, Any]) -> dict[str, Any]:
    """One SITL flight: the motors with any event (output or health), each labelled motor's
    first event against its label, the others blamed, control lost against the ground strike,
    and the lead of each first event over ArduCopter's own thrust-loss message."""
    s = run.summary
    events = s["events"] + s.get("output_events", [])
    first: dict[int, float] = {}
    for e in events:
        first[e["rotor"]] = min(first.get(e["rotor"], math.inf), e["onset"])
    lost = s["control_lost"]
    lost_t = None if lost is None else lost["time"]
    delays = {r: first[r] - label["label"][r] if r in first else None for r in label["motors"]}
    loss = label["thrust_loss"]
    leads = {r: None if loss is None or r not in first else loss - first[r] for r in first}
    strike = label["strike"]
    lost_ok = lost_t is None if strike is None else lost_t is not None and lost_t < strike
    return {
        "log": name,
        "motors": label["motors"],
        "named": sorted(first),
        "others": sorted(set(first) - set(label["motors"])),
        "delays": delays,
        "leads": leads,
        "control_lost": lost_t,
        "strike": strike,
        "lost_ok": lost_ok,
        "output_events": len(s.get("output_events", [])),
        "explained": len(s.get("explained_events", [])),
    }


def ardupilot_goal(row: dict[str, Any]) -> bool:
    """Exactly the labelled motors, each within ARDUPILOT_WITHIN of its label and before the
    autopilot's own message, and control lost before the ground strike (never without one)."""
    return (
        row["named"] == sorted(row["motors"])
        and all(d is not None and abs(d) <= ARDUPILOT_WITHIN for d in row["delays"].values())
        and all(lead is None or lead > 0 for lead in row["leads"].values())
        and row["lost_ok"]
    )
