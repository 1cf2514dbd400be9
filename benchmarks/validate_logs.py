"""Diagnosis against known truth: every labelled log replayed with the smoothed and with the
causal (on-board) estimate, one table row each.

Logs: the seven RflyMAD HIL logs (../shared, config `rflymad-hil` unchanged; motor 1 fails at
its PWM jump), the synthetic cases of tests/realistic_log.py (written to a temporary folder;
truth from their scenario), and the shared px4-quadx log, whose truth we do not have: its
events only. Then the twenty ArduPilot SITL flights of ../shared, replayed without a config
(labels from their README), and every labelled PX4 log with and without its config. Metrics
and goals: tests/log_metrics.py (shared with tests/test_validation.py).

    python benchmarks/validate_logs.py [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import log_metrics as lm  # noqa: E402
import realistic_log as rl  # noqa: E402
from quadcap import load_config, replay  # noqa: E402
from quadcap.schema import packaged_config  # noqa: E402

ESTIMATES = (("smoothed", False), ("causal", True))


def rows_of(name, path, config, faults, true_k=None, kind="") -> list[dict]:
    rows = []
    for _, causal in ESTIMATES:
        run = replay.replay(path, config, causal=causal)
        row = lm.score(name, run, faults, None if true_k is None else true_k(run.time))
        row["kind"] = kind
        rows.append(row)
    if true_k is not None:
        rows[0]["k_rms_ratio"] = lm.error_ratio(rows[0], rows[1])
    return rows


def collect(folder: Path) -> list[dict]:
    rows = []
    rflymad = load_config(packaged_config("rflymad-hil"))
    for name, path, faults in lm.rflymad_logs():
        rows += rows_of(name, path, rflymad, faults, kind="rflymad")
    px4 = rl.px4_quadx()
    for case in rl.CASES:
        log = rl.write_case(case, folder)
        rows += rows_of(case.name, log.ulg, log.config, log.truth(), log.true_k, "synthetic")
        rows[-2]["seeds"] = rows[-1]["seeds"] = [case.seed, case.log_seed]
    rows += rows_of(rl.REAL_LOG.name, rl.REAL_LOG, px4, None, kind="no truth")
    return rows


def _f(value, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return format(value, spec)


def goal_mark(row: dict) -> str:
    if row["kind"] == "rflymad":
        return "met" if lm.rflymad_goal(row) else "MISSED"
    if row["kind"] == "synthetic":
        ok = lm.synthetic_goal(row)
        if "k_rms_ratio" in row:
            ok = ok and row["k_rms_ratio"] is not None and row["k_rms_ratio"] <= lm.RATIO_GOAL
        return "met" if ok else "MISSED"
    return ""


def table(rows: list[dict]) -> str:
    head = (
        f"{'log':<27} {'estimate':<8} {'delay s':>11} {'isol':>4} {'FA':>3} {'level err':>11} "
        f"{'scatter':>7} {'worst FA':>8} {'k rms':>6} {'ratio':>5} {'k1<=.2':>6} "
        f"{'lost s':>7}  goal"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if r["kind"] == "no truth":
            continue
        dets = r["detections"]
        lost = r["control_lost"]
        lines.append(
            f"{r['log'][:27]:<27} {r['estimate']:<8} "
            f"{'/'.join(_f(d['delay']) for d in dets) or '-':>11} "
            f"{'yes' if r['isolated'] else 'no':>4} {r['false_alarms']:>3} "
            f"{'/'.join(_f(d['level_error'], '+.2f') for d in dets) or '-':>11} "
            f"{_f(r['healthy_scatter'], '.3f'):>7} {_f(r['worst_false_alarm']):>8} "
            f"{_f(r.get('k_rms'), '.3f'):>6} {_f(r.get('k_rms_ratio')):>5} "
            f"{_f(r.get('k_low_after')):>6} "
            f"{_f(None if lost is None else lost['time'], '.2f'):>7}  {goal_mark(r)}"
        )
    return "\n".join(lines)


def goals(rows: list[dict]) -> list[str]:
    flymad = [r for r in rows if r["kind"] == "rflymad"]
    out = []
    for estimate, _ in ESTIMATES:
        mine = [r for r in flymad if r["estimate"] == estimate]
        met = sum(lm.rflymad_goal(r) for r in mine)
        out.append(
            f"RflyMAD ({estimate}): {met}/{len(mine)} with a motor-1 event within "
            f"{lm.RFLYMAD_WITHIN} s, no healthy-rotor event, none before the fault "
            f"(goal 7/7: {'met' if met == len(mine) == 7 else 'MISSED'})"
        )
        fast = sum(r.get("k_low_after") is not None for r in mine)
        out.append(
            f"RflyMAD ({estimate}): k_1 <= {lm.FAST_K} within {lm.FAST_WITHIN} s of the "
            f"fault in {fast}/{len(mine)}"
        )
    ratios = [r for r in rows if "k_rms_ratio" in r]
    within = sum(r["k_rms_ratio"] is not None and r["k_rms_ratio"] <= lm.RATIO_GOAL for r in ratios)
    out.append(
        f"synthetic: smoothed k error <= {lm.RATIO_GOAL} x causal in {within}/{len(ratios)} "
        f"(goal all: {'met' if within == len(ratios) else 'MISSED'})"
    )
    synth = [r for r in rows if r["kind"] == "synthetic"]
    out.append(
        f"synthetic: right rotor within {lm.SYNTHETIC_WITHIN} s, level within "
        f"{lm.LEVEL_WITHIN}, no false alarm in {sum(map(lm.synthetic_goal, synth))}/{len(synth)}"
        " rows"
    )
    return out


def events_text(rows: list[dict]) -> str:
    lines = []
    for r in rows:
        if r["kind"] != "no truth":
            continue
        lost = r["control_lost"]
        lines.append(
            f"{r['log']} ({r['estimate']}, no truth): {len(r['events'])} events"
            + (f", control lost at {lost['time']:.2f} s ({lost['reason']})" if lost else "")
        )
        for e in r["events"]:
            end = "-" if e["end"] is None else f"{e['end']:.2f}"
            lines.append(
                f"  rotor {e['rotor']}: {e['onset']:.2f} to {end} s ({e['ended']}), "
                f"health {e['health']:.2f}"
            )
    return "\n".join(lines)


def ardupilot_rows() -> list[dict]:
    """The twenty ArduCopter SITL flights, replayed without a config (the vehicle from the
    log), one row each (tests/log_metrics.py score_ardupilot)."""
    rows = []
    for name, label in sorted(lm.ardupilot_labels().items()):
        started = time.perf_counter()
        run = replay.replay(lm.ARDUPILOT / name, None)
        row = lm.score_ardupilot(name, run, label)
        row["seconds"] = time.perf_counter() - started
        rows.append(row)
    return rows


def ardupilot_table(rows: list[dict]) -> str:
    head = (
        f"{'flight':<17} {'motors':<7} {'named':<9} {'delay s':<13} {'others':<7} "
        f"{'lead s':<12} {'lost s':>7} {'strike':>7} {'time s':>6}  goal"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['log']:<17} {' '.join(map(str, r['motors'])):<7} "
            f"{' '.join(map(str, r['named'])) or '-':<9} "
            f"{'/'.join(_f(v, '+.2f') for v in r['delays'].values()):<13} "
            f"{' '.join(map(str, r['others'])) or '-':<7} "
            f"{'/'.join(_f(r['leads'].get(m)) for m in r['motors']):<12} "
            f"{_f(r['control_lost']):>7} {_f(r['strike']):>7} {r['seconds']:>6.1f}  "
            f"{'met' if lm.ardupilot_goal(r) else 'MISSED'}"
        )
    met = sum(map(lm.ardupilot_goal, rows))
    exact = sum(r["named"] == sorted(r["motors"]) for r in rows)
    lines.append(
        f"ArduPilot SITL, no config: {met}/{len(rows)} meet every goal (exactly the labelled "
        f"motors, each within {lm.ARDUPILOT_WITHIN} s of its label and before ArduCopter's "
        f"message, control lost before the ground strike); exactly the motors in {exact}"
    )
    return "\n".join(lines)


def zero_config_rows() -> list[dict]:
    """Every labelled PX4 log replayed with its packaged config and without one: the smoothed
    events side by side (same rotors, onsets within 0.1 s, levels within 0.05)."""
    rows = []
    logs = [(name, path, "rflymad-hil") for name, path, _ in lm.rflymad_logs()]
    logs.append((rl.REAL_LOG.name, rl.REAL_LOG, "px4-quadx"))
    for name, path, packaged in logs:
        given = replay.replay(path, load_config(packaged_config(packaged))).summary["events"]
        found = replay.replay(path, None).summary["events"]
        same = len(given) == len(found) and all(
            a["rotor"] == b["rotor"]
            and abs(a["onset"] - b["onset"]) <= 0.1
            and abs(a["health"] - b["health"]) <= 0.05
            for a, b in zip(given, found, strict=False)
        )
        rows.append({"log": name, "config": given, "no config": found, "same": same})
    return rows


def zero_config_table(rows: list[dict]) -> str:
    def events(es: list[dict]) -> str:
        return ", ".join(f"{e['rotor']}@{e['onset']:.2f} ({e['health']:.2f})" for e in es) or "-"

    lines = [f"{'log':<27} {'same':<4}  with its config | without a config"]
    for r in rows:
        lines.append(
            f"{r['log'][:27]:<27} {'yes' if r['same'] else 'no':<4}  {events(r['config'])} | "
            f"{events(r['no config'])}"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="quadcap-validate-") as folder:
        rows = collect(Path(folder))
    if args.json:
        print(json.dumps(rows, indent=1, default=float))
        return
    print(table(rows))
    print()
    print("\n".join(goals(rows)))
    print()
    print("synthetic seeds (simulation, log): " + ", ".join(
        f"{c.name} {c.seed}/{c.log_seed}" for c in rl.CASES))  # fmt: skip
    print(events_text(rows))
    print()
    print(ardupilot_table(ardupilot_rows()))
    print()
    print(zero_config_table(zero_config_rows()))
    print(f"\nin {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
