"""The diagnosis against known truth (benchmarks/validate_logs.py prints the same rows): the
synthetic cases of realistic_log.py and the seven labelled RflyMAD logs, scored by
log_metrics.py, and the synthetic logs against the real log they imitate."""

from __future__ import annotations

import log_metrics as lm
import numpy as np
import pytest
import realistic_log as rl
from quadcap import load_config, parse_config, replay
from quadcap.schema import packaged_config

ESTIMATES = ("smoothed", "causal")
needs_real = pytest.mark.shared_data("px4-quadx-rotor-faults")
needs_rflymad = pytest.mark.shared_data("rflymad-hil-motor-failure")


def _rows(path, config, faults, true_k=None) -> dict[str, dict]:
    rows = {}
    for estimate in ESTIMATES:
        run = replay.replay(path, config, causal=estimate == "causal")
        assert run.summary["estimate"] == estimate
        rows[estimate] = lm.score(
            path.name, run, faults, None if true_k is None else true_k(run.time)
        )
    return rows


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> dict[str, dict[str, dict]]:
    """Rows of every case (slow ones included: the whole set takes about 2 s)."""
    folder = tmp_path_factory.mktemp("realistic")
    out = {}
    for case in rl.CASES:
        log = rl.write_case(case, folder)
        print(f"{case.name}: seeds {case.seed} (simulation), {case.log_seed} (log)")
        out[case.name] = _rows(log.ulg, log.config, log.truth(), log.true_k)
    return out


@pytest.fixture(scope="module")
def rflymad() -> dict[str, dict[str, dict]]:
    config = load_config(packaged_config("rflymad-hil"))
    return {name: _rows(path, config, faults) for name, path, faults in lm.rflymad_logs()}


# ---------------------------------------------------------------- the synthetic logs' realism


@needs_real
def test_real_log_measures_as_documented():
    m = rl.measure()
    assert m["rates_hz"] == pytest.approx(
        {
            "vehicle_attitude": 20.0,
            "vehicle_angular_velocity": 50.0,
            "vehicle_local_position": 10.0,
            "actuator_outputs": 10.0,
            "vehicle_land_detected": 1.0,
        },
        rel=0.02,
    )
    assert m["healthy_blocks"] == 42
    assert m["noise"]["angle"] == pytest.approx([0.0026, 0.0021, 0.0010], rel=0.05)
    assert m["noise"]["rate"] == pytest.approx([0.107, 0.090, 0.041], rel=0.05)
    assert [m["noise"]["h"], m["noise"]["v_h"]] == pytest.approx([0.0054, 0.0057], rel=0.05)
    assert m["oscillation_hz"] == pytest.approx(7.8, abs=0.2)
    assert m["unexplained_acceleration"] == pytest.approx([7.2, 5.7, 0.49, 0.077], rel=0.05)


@needs_real
def test_synthetic_hover_measures_like_the_real_log(tmp_path):
    real = rl.measure()
    fake = rl.measure(rl.write_case(rl.CASES[0], tmp_path).csv)
    for topic, rate in real["rates_hz"].items():
        assert fake["rates_hz"][topic] == pytest.approx(rate, rel=0.03), topic
    pairs = [
        *zip(real["noise"]["angle"], fake["noise"]["angle"], strict=True),
        *zip(real["noise"]["rate"], fake["noise"]["rate"], strict=True),
        (real["noise"]["h"], fake["noise"]["h"]),
        (real["noise"]["v_h"], fake["noise"]["v_h"]),
        *zip(real["unexplained_acceleration"], fake["unexplained_acceleration"], strict=True),
    ]
    for a, b in pairs:
        assert 0.5 <= b / a <= 2.0, (a, b)
    assert fake["oscillation_hz"] == pytest.approx(real["oscillation_hz"], abs=0.5)


# ---------------------------------------------------------------- synthetic cases


def _case_params():
    for case in rl.CASES:
        for estimate in ESTIMATES:
            marks = [pytest.mark.slow] if case.slow else []
            yield pytest.param(case.name, estimate, marks=marks, id=f"{case.name}-{estimate}")


@pytest.mark.parametrize(("name", "estimate"), list(_case_params()))
def test_synthetic_case_is_diagnosed(synthetic, name, estimate):
    """Right rotor, onset within 0.5 s, level within 0.1, no false alarm (healthy: no event)."""
    row = synthetic[name][estimate]
    assert row["false_alarms"] == 0, row["events"]
    for d in row["detections"]:
        assert d["delay"] is not None, (d, row["events"])
        assert d["delay"] <= lm.SYNTHETIC_WITHIN, d
        assert abs(d["level_error"]) <= lm.LEVEL_WITHIN, d
    assert lm.synthetic_goal(row)


def test_smoothed_k_error_is_at_most_half_the_causal(synthetic):
    ratios = {
        name: lm.error_ratio(rows["smoothed"], rows["causal"]) for name, rows in synthetic.items()
    }
    assert all(r is not None and r <= lm.RATIO_GOAL for r in ratios.values()), ratios


# ---------------------------------------------------------------- RflyMAD


@needs_rflymad
@pytest.mark.parametrize("estimate", ESTIMATES)
def test_rflymad_motor_1_within_0p3_s_and_nothing_else(rflymad, estimate):
    """7/7: a motor-1 event within 0.3 s of the PWM jump, no healthy-rotor event, no event
    before the fault."""
    missed = {name: rows[estimate] for name, rows in rflymad.items()}
    missed = {n: r for n, r in missed.items() if not lm.rflymad_goal(r)}
    assert not missed, {n: (r["detections"], r["events"]) for n, r in missed.items()}


# ---------------------------------------------------------------- noise from the log


def test_measurement_noise_from_the_log_diagnoses_as_the_hand_tuned_one(tmp_path):
    """A config without estimator.R: the replay takes R from the log's innovations (covariance
    matching). On a synthetic step fault the events and the k error are those of the packaged
    hand-tuned R, and the attitude and height noise found are the real log's that the synthetic
    one imitates (test_real_log_measures_as_documented: 0.0026, 0.0021 rad, 0.0054 m)."""
    case = next(c for c in rl.CASES if c.name == "step-0.5-r3")
    log = rl.write_case(case, tmp_path)
    data = rl.px4_quadx_data()
    tuned = replay.replay(log.ulg, parse_config(data))
    del data["estimator"]["R"]
    found = replay.replay(log.ulg, parse_config(data))
    noise = found.summary["measurement_noise"]
    assert noise["source"] == "log" and tuned.summary["measurement_noise"]["source"] == "config"
    sd = np.sqrt(noise["R"])
    assert sd[[0, 1, 3]] == pytest.approx([0.0026, 0.0021, 0.0054], rel=0.3)
    rows = [lm.score("x", run, log.truth(), log.true_k(run.time)) for run in (tuned, found)]
    assert [(e["rotor"], e["ended"]) for e in rows[1]["events"]] == [
        (e["rotor"], e["ended"]) for e in rows[0]["events"]
    ]
    assert rows[1]["k_rms"] == pytest.approx(rows[0]["k_rms"], rel=0.1)
