"""Replay of PX4 flight logs: the C++ loop against its NumPy port, rotor health recovered from
synthetic logs with known truth (ULog and ulog2csv), reading edge cases, bad input, fault
events, and the shared real log."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import numpy as np
import pytest
import quadcap
from quadcap import flightlog, replay
from quadcap.config import EventRule, parse_config
from quadcap.formats import replay as fmt
from quadcap.scenario import plan, simulate
from quadcap.schema import ConfigError, packaged_config, read_yaml
from reference_replay import replay_reference
from synthetic_log import BOOT_OFFSET, LogPlan, quaternion_from_euler, write_log, write_ulog

SHARED_LOG = Path(__file__).resolve().parents[1].parent / "shared/data/px4-quadx-rotor-faults"
# Smoothed k_hat error tolerance against the truth, per rotor, RMS over the run from 1 s after
# take-off and after each fault onset (the filter's settling time).
K_RMS = 0.035
SETTLE = 1.0  # s


def quad_data(faults: list, duration: float = 14.0, **sim) -> dict:
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = faults
    data["sim"]["duration"] = duration
    data["sim"].update(sim)
    return data


def hexa_data(faults: list, duration: float = 12.0) -> dict:
    """Du's PNPNPN hexacopter logging normalised actuator_motors (PX4 >= 1.14), read through
    THR_MDL_FAC; the filter tuned for the log's noise like the quadrotor's."""
    data = read_yaml(packaged_config("hexa-scenario"))
    quad = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = faults
    data["sim"]["duration"] = duration
    data["estimator"]["R"] = quad["estimator"]["R"]
    data["estimator"]["Q"] = quad["estimator"]["Q"]
    data["estimator"]["R_d"] = [6 * 1.0, 0.227, 0.227, 0.06]  # 1 N^2/s a rotor, diag(B_f B_f^T)
    data["log"] = {"motors": [1, 2, 3, 4, 5, 6], "thrust": {"model": "thr_mdl_fac"}}
    return data


def truth_on(run, time: np.ndarray, key: str, ground: float = 0.0) -> np.ndarray:
    t_sim = np.asarray(run.result.time)
    values = np.asarray(getattr(run.result, key))
    t = time - BOOT_OFFSET - ground
    return np.column_stack([np.interp(t, t_sim, values[:, j]) for j in range(values.shape[1])])


def k_rms(run, rep, onsets: list[float], ground: float = 0.0, key=fmt.SMOOTHED_K) -> np.ndarray:
    t = rep.time - BOOT_OFFSET - ground
    keep = t >= SETTLE
    for onset in onsets:
        keep &= ~((t >= onset) & (t < onset + SETTLE))
    err = rep.arrays[key] - truth_on(run, rep.time, "k", ground)
    return np.sqrt(np.mean(err[keep] ** 2, axis=0))


@pytest.fixture(scope="module")
def quad_step(tmp_path_factory):
    data = quad_data([{"rotor": 2, "step": {"at": 6.0, "to": 0.7}}])
    run = simulate(parse_config(data), seed=5)
    ulg, csv = write_log(run, LogPlan(seed=2), tmp_path_factory.mktemp("quad"))
    return data, run, ulg, csv


@pytest.fixture(scope="module")
def quad_healthy(tmp_path_factory):
    data = quad_data([], duration=20.0)
    run = simulate(parse_config(data), seed=6)
    ulg, csv = write_log(run, LogPlan(seed=3), tmp_path_factory.mktemp("healthy"))
    return data, run, ulg, csv


# ---------------------------------------------------------------- the loop


PORT_KEYS = (
    ("x_hat", fmt.ESTIMATE_X),
    ("d_hat", fmt.ESTIMATE_D),
    ("k_hat", fmt.ESTIMATE_K),
    ("P", fmt.P),
    ("rho_fit", fmt.RHO_FIT),
    ("rho_exact", fmt.RHO_EXACT),
    ("x_error", fmt.X_ERROR),
)


def _compare_with_port(data: dict, log_plan: LogPlan, seed: int, atol: float) -> None:
    config = parse_config(data)
    run = simulate(config, seed=seed)
    p = plan(config)
    af = config.airframe
    flight = flightlog.align(
        flightlog.read_ulog(write_log(run, log_plan, Path(_tmp()))[0]), config.log, af.f_max
    )
    arrays = replay.assess(p, flight).arrays

    def acai(k):
        return quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point)

    # the port runs the core loop alone: on the commands assess() gave the core (thrust scale
    # of the first hover and the common scale applied), over a flight that is assessable
    assert np.isfinite(arrays[fmt.P]).all()
    ref = replay_reference(p, flight.x, arrays[fmt.COMMAND_F], flight.dt, acai)
    assert np.min(ref["k_hat"]) < 0.8  # the fault is seen (the bounded solve is exercised)
    for key, name in PORT_KEYS:
        np.testing.assert_allclose(arrays[name], ref[key], rtol=0, atol=atol, err_msg=key)


def test_replay_loop_matches_numpy_port():
    """C++ run_replay and the NumPy port agree to 1e-9 on a short synthetic log (ACAI measure,
    recomputed directly by the port)."""
    data = quad_data([{"rotor": 1, "step": {"at": 0.5, "to": 0.6}}], duration=1.5)
    data["assessment"] = {
        "measure": "acai",
        "rho_fit": {"family": "quadratic", "coefficients": [0.0, 2.0, -1.0]},
        "epsilon": 0.4,
    }
    _compare_with_port(data, LogPlan(seed=1), 1, 1e-9)


def test_hexacopter_replay_loop_matches_numpy_port():
    data = hexa_data([{"rotor": 1, "step": {"at": 0.3, "to": 0.5}}], duration=0.8)
    kept = {k: v for k, v in data["assessment"].items() if k not in ("T", "N")}
    data["assessment"] = {**kept, "measure": "acai"}  # the port recomputes ACAI directly
    _compare_with_port(data, LogPlan(seed=4, commands="actuator_motors", f_max=6.125), 2, 1e-7)


def _tmp() -> str:
    import tempfile

    return tempfile.mkdtemp(prefix="quadcap-replay-")


# ---------------------------------------------------------------- known truth


@pytest.mark.parametrize("form", ["ulg", "csv"])
def test_step_fault_recovered_from_quadrotor_log(quad_step, form):
    data, run, ulg, csv = quad_step
    rep = replay.replay(ulg if form == "ulg" else csv, parse_config(data))
    assert rep.flight.rate_topic == "vehicle_angular_velocity"
    assert rep.flight.dt == pytest.approx(1 / 250, rel=0.05)
    assert np.all(k_rms(run, rep, [6.0]) < K_RMS)
    (event,) = rep.summary["events"]
    assert event["rotor"] == 2
    assert event["onset"] - BOOT_OFFSET == pytest.approx(6.0, abs=0.3)
    assert event["end"] is None
    assert event["health"] == pytest.approx(0.7, abs=0.03)
    # States on the one clock track the truth to the logged noise.
    err = rep.arrays[fmt.ESTIMATE_X] - truth_on(run, rep.time, "x")
    assert np.sqrt(np.mean(err[:, :3] ** 2)) < 0.003  # rad


def test_ulog_and_csv_give_the_same_assessment(quad_step):
    data, _, ulg, csv = quad_step
    rc = parse_config(data)
    a, b = replay.replay(ulg, rc), replay.replay(csv, rc)
    np.testing.assert_allclose(a.time, b.time, atol=1e-9)
    # ulog2csv prints float32 with ~7 digits: the same signals to that precision.
    np.testing.assert_allclose(a.arrays[fmt.ESTIMATE_K], b.arrays[fmt.ESTIMATE_K], atol=1e-4)
    assert a.summary["log"]["sys_name"] == "PX4" and b.summary["log"]["format"] == "ulog2csv"


def test_healthy_flight_has_no_events(quad_healthy):
    data, run, ulg, _ = quad_healthy
    rep = replay.replay(ulg, parse_config(data))
    k = rep.arrays[fmt.ESTIMATE_K]
    t = rep.time - BOOT_OFFSET
    assert rep.summary["events"] == []
    # The rule's margin: a healthy k_hat stays well inside the smallest loss an event reports.
    assert k[t > SETTLE].min() > 1 - EventRule().min_loss + 0.1
    assert rep.summary["hover_infeasible"] == []


def test_ramp_fault_hexacopter_actuator_motors(tmp_path):
    data = hexa_data([{"rotor": 3, "ramp": {"start": 3.0, "rate": 0.05, "floor": 0.55}}])
    run = simulate(parse_config(data), seed=8)
    plan = LogPlan(seed=5, commands="actuator_motors", f_max=6.125)
    ulg, _ = write_log(run, plan, tmp_path)
    rep = replay.replay(ulg, parse_config(data))
    assert rep.flight.command_topic == "actuator_motors"
    assert rep.flight.thrust_info["fac"] == pytest.approx(0.3)
    assert rep.flight.thrust_info["fac_source"] == "log parameter THR_MDL_FAC"
    # Six rotors, four equations: k_hat of the failing rotor wanders along the null space of
    # B_f diag(f_c) with the noise, as in the simulation itself (its own RMS error, from the
    # 1 kHz truth measurements, is the reference); the healthy rotors stay within K_RMS.
    rms = k_rms(run, rep, [])
    assert rms[2] < 1.2 * run.summary["k_hat_rms"][2]
    assert np.all(np.delete(rms, 2) < K_RMS)
    (event,) = rep.summary["events"]
    assert event["rotor"] == 3 and event["end"] is None
    # The truth passes 0.85 at 3 + 0.15 / 0.05 = 6 s; the wandering k_hat_3 stays below it for
    # the rule's 1 s only later (7.75 s with this seed).
    assert 5.5 <= event["onset"] - BOOT_OFFSET <= 8.5


# ---------------------------------------------------------------- reading edge cases


def test_disarmed_start_is_outside_the_flight_window(tmp_path):
    data = quad_data([{"rotor": 4, "step": {"at": 4.0, "to": 0.75}}], duration=9.0)
    run = simulate(parse_config(data), seed=9)
    ulg, _ = write_log(run, LogPlan(seed=6, ground=5.0), tmp_path)
    rep = replay.replay(ulg, parse_config(data))
    takeoff = BOOT_OFFSET + 5.0
    assert rep.flight.window_source == "vehicle_land_detected"
    assert takeoff <= rep.time[0] <= takeoff + 1.01  # the first airborne 1 Hz sample
    assert np.all(k_rms(run, rep, [4.0], ground=5.0) < K_RMS)
    # --start/--end override the detector.
    rep2 = replay.replay(ulg, parse_config(data), start=takeoff + 2, end=takeoff + 8)
    assert rep2.flight.window_source == "arguments"
    assert rep2.time[0] >= takeoff + 2 and rep2.time[-1] <= takeoff + 8


def test_second_topic_instance_is_ignored(quad_step, tmp_path):
    data, run, _, _ = quad_step
    rc = parse_config(data)
    one, _ = write_log(run, LogPlan(seed=2), tmp_path / "one")
    two, _ = write_log(run, LogPlan(seed=2, second_instance=True), tmp_path / "two")
    assert ("vehicle_angular_velocity", 1) in flightlog.read_ulog(two).topics
    a, b = replay.replay(one, rc), replay.replay(two, rc)
    np.testing.assert_array_equal(a.arrays[fmt.ESTIMATE_K], b.arrays[fmt.ESTIMATE_K])


def test_log_cut_mid_message_reads_the_complete_messages(quad_step, tmp_path):
    data, _, ulg, csv = quad_step
    rc = parse_config(data)
    whole = replay.replay(ulg, rc)
    raw = ulg.read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(raw[: int(len(raw) * 0.8) + 5])  # mid-message, almost surely
    part = replay.replay(cut, rc)
    assert part.summary["log"]["truncated"] or part.time[-1] < whole.time[-1]
    assert whole.time[-1] - part.time[-1] > 1.0
    # The clock's period is the median of the remaining samples: compare on the cut log's clock.
    k_whole = whole.arrays[fmt.ESTIMATE_K]
    k_whole = np.column_stack([np.interp(part.time, whole.time, c) for c in k_whole.T])
    diff = part.arrays[fmt.ESTIMATE_K] - k_whole
    assert np.abs(diff).max() < 0.05 and np.sqrt(np.mean(diff**2)) < 0.005
    # A CSV export cut mid-line: the partial row is dropped.
    folder = tmp_path / "csv"
    shutil.copytree(csv, folder)
    target = next(folder.glob("*_vehicle_attitude_0.csv"))
    text = target.read_text()
    target.write_text(text[: len(text) - 40])
    assert replay.replay(folder, rc).summary["log"]["truncated"]


def test_quaternion_reset_and_yaw_through_pi(tmp_path):
    """Yaw from just below pi to beyond it (atan2 wraps to -pi), plus an EKF2 heading reset of
    0.5 rad: the replayed yaw follows the truth continuously."""
    data = quad_data([], duration=6.0, initial_state={"psi": 3.05, "h": 10.0})
    data["controller"]["reference"] = {"h": 10.0, "psi": 3.35}
    run = simulate(parse_config(data), seed=10)
    assert np.asarray(run.result.x)[:, 2].max() > np.pi  # the truth crosses pi
    ulg, _ = write_log(run, LogPlan(seed=7, yaw_reset=(3.0, 0.5)), tmp_path)
    rep = replay.replay(ulg, parse_config(data))
    psi = rep.flight.x[:, 2]
    truth = truth_on(run, rep.time, "x")[:, 2]
    assert np.abs(psi - truth).max() < 0.02
    assert rep.summary["events"] == []


def test_euler_from_quaternion_inverts_the_writer():
    rng = np.random.default_rng(0)
    angles = np.column_stack(
        [rng.uniform(-1.2, 1.2, 200), rng.uniform(-1.2, 1.2, 200), rng.uniform(-3.1, 3.1, 200)]
    )
    q = quaternion_from_euler(angles)
    np.testing.assert_allclose(flightlog.euler_from_quaternion(q), angles, atol=1e-12)
    np.testing.assert_allclose(flightlog.euler_from_quaternion(-q), angles, atol=1e-12)


def test_sensor_combined_gives_the_rates_when_angular_velocity_is_absent(quad_step, tmp_path):
    data, run, _, _ = quad_step
    ulg, _ = write_log(run, LogPlan(seed=2, rate_topic="sensor_combined"), tmp_path)
    rep = replay.replay(ulg, parse_config(data))
    assert rep.flight.rate_topic == "sensor_combined"
    assert np.all(k_rms(run, rep, [6.0]) < K_RMS)


# ---------------------------------------------------------------- bad input


def _without(csv: Path, topic: str, tmp_path: Path) -> Path:
    folder = tmp_path / f"no-{topic}"
    shutil.copytree(csv, folder)
    for p in folder.glob(f"*_{topic}_0.csv"):
        p.unlink()
    return folder


@pytest.mark.parametrize(
    ("topic", "message"),
    [
        ("vehicle_attitude", r"topic vehicle_attitude missing"),
        ("vehicle_local_position", r"topic vehicle_local_position missing"),
        (
            "vehicle_angular_velocity",
            r"no body-rate topic \(needs one of vehicle_angular_velocity, sensor_combined\)",
        ),
        (
            "actuator_outputs",
            r"no motor command topic \(needs one of actuator_motors, actuator_outputs",
        ),
        ("vehicle_land_detected", r"topic vehicle_land_detected missing"),
    ],
)
def test_missing_topic_is_named(quad_step, tmp_path, topic, message):
    data, _, _, csv = quad_step
    with pytest.raises(ConfigError, match=message):
        replay.replay(_without(csv, topic, tmp_path), parse_config(data))


def test_missing_chosen_rate_topic_names_the_alternative(quad_step):
    data, _, ulg, _ = quad_step
    data = copy.deepcopy(data)
    data["log"]["rates"] = "sensor_combined"
    with pytest.raises(ConfigError, match=r"sensor_combined missing \(alternatives: vehicle_ang"):
        replay.replay(ulg, parse_config(data))


def test_not_a_ulog_and_header_only(quad_step, tmp_path):
    data, _, ulg, _ = quad_step
    rc = parse_config(data)
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"not a log at all, really not")
    with pytest.raises(ConfigError, match=r"junk\.ulg: not a readable ULog file"):
        replay.replay(junk, rc)
    short = tmp_path / "short.ulg"
    short.write_bytes(ulg.read_bytes()[:300])  # cut inside the definitions: no data at all
    with pytest.raises(ConfigError, match=r"short\.ulg: (not a readable|topic|no )"):
        replay.replay(short, rc)
    with pytest.raises(ConfigError, match=r"nothing\.ulg: no such file"):
        replay.replay(tmp_path / "nothing.ulg", rc)


def test_motor_count_differs_from_the_airframe(tmp_path):
    data = hexa_data([], duration=2.0)
    run = simulate(parse_config(data), seed=1)
    ulg, _ = write_log(run, LogPlan(seed=1, commands="actuator_motors", f_max=6.125), tmp_path)
    quad = quad_data([])
    quad["log"]["thrust"] = {"model": "thr_mdl_fac"}
    with pytest.raises(
        ConfigError, match=r"actuator_motors drives 6 motor outputs .* airframe has 4"
    ):
        replay.replay(ulg, parse_config(quad))


@pytest.mark.parametrize(
    ("thrust", "message"),
    [
        ({"model": "rotor_speed", "c_t": -1e-5, "a": 1148.0, "b": 0.0}, r"negative thrust"),
        ({"model": "thr_mdl_fac", "fac": 1.5}, r"negative thrust"),
        ({"model": "cubic"}, r"log\.thrust\.model: expected one of thr_mdl_fac, rotor_speed"),
    ],
)
def test_bad_thrust_models(quad_step, thrust, message):
    data, _, ulg, _ = quad_step
    data = copy.deepcopy(data)
    data["log"]["thrust"] = thrust
    with pytest.raises(ConfigError, match=message):
        replay.replay(ulg, parse_config(data))


def test_bad_windows(quad_step):
    data, _, ulg, _ = quad_step
    rc = parse_config(data)
    with pytest.raises(ConfigError, match=r"^start: 30 s is not before `end` \(25 s\)"):
        replay.replay(ulg, rc, start=30.0, end=25.0)
    with pytest.raises(ConfigError, match=r"^start: 1000 s is at or after the log's end \(the"):
        replay.replay(ulg, rc, start=1000.0, end=1001.0)
    with pytest.raises(ConfigError, match=r"^end: 5 s is at or before the log's start"):
        replay.replay(ulg, rc, end=5.0)
    with pytest.raises(ConfigError, match=r"empty flight window \(from 25\.000 s to 25\.001 s"):
        replay.replay(ulg, rc, start=25.0, end=25.001)


def test_never_airborne_is_an_empty_window(tmp_path):
    topics = {
        ("vehicle_land_detected", 0): (
            [("uint64_t", "timestamp"), ("bool", "landed")],
            {"timestamp": np.arange(1, 5, dtype=np.uint64) * 1000000, "landed": np.ones(4)},
        )
    }
    ulg = write_ulog(tmp_path / "ground.ulg", topics)
    with pytest.raises(ConfigError, match=r"empty flight window .*never leaves the ground"):
        flightlog.flight_window(flightlog.read_ulog(ulg))


@pytest.mark.parametrize(
    ("log", "message"),
    [
        ({"motors": [1, 2, 2, 4]}, r"log\.motors: expected each rotor 1\.\.4 exactly once"),
        ({"pwm": {"min": 2000, "max": 1000}}, r"log\.pwm\.max: expected a number > min"),
        ({"rates": "gyro"}, r"log\.rates: expected one of auto, vehicle_angular_velocity"),
        (
            {"events": {"min_loss": 1.5}},
            r"log\.events\.min_loss: .*< 1",
        ),
        ({"colour": 1}, r"log\.colour: unknown key"),
    ],
)
def test_bad_log_section(log, message):
    data = quad_data([])
    data["log"].update(log)
    with pytest.raises(ConfigError, match=message):
        parse_config(data)


# ---------------------------------------------------------------- events


def test_intervals():
    t = np.arange(0, 20, 0.01)
    assert replay.intervals(t, (t >= 3) & (t < 4)) == [[pytest.approx(3.0), pytest.approx(4.0)]]


# ---------------------------------------------------------------- the shared real log


@pytest.mark.shared_data("px4-quadx-rotor-faults")
def test_shared_log_runs_and_finds_events(tmp_path):
    """`quadcap replay ../shared/data/px4-quadx-rotor-faults --config px4-quadx` runs and finds
    at least one event (nothing is asserted about the log's truth)."""
    import json

    out = tmp_path / "shared.h5"
    result = _cli(["replay", str(SHARED_LOG), "--config", "px4-quadx", "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["command_topic"] == "actuator_outputs"
    assert summary["window_source"] == "vehicle_land_detected"
    assert len(summary["events"]) >= 1
    arrays = fmt.read(out).arrays
    assessed = np.isfinite(arrays[fmt.P])
    assert assessed.mean() > 0.9  # on the ground before take-off and after touch-down: NaN
    assert np.all(np.isfinite(arrays[fmt.ESTIMATE_K][assessed]))


def test_a_folder_of_ulog_files_is_many_logs(quad_step, tmp_path):
    _, _, ulg, csv_folder = quad_step
    folder = tmp_path / "fleet"
    folder.mkdir()
    for name in ("b.ulg", "a.ulg"):
        shutil.copy(ulg, folder / name)
    logs = replay.expand_logs([str(folder), str(csv_folder)])
    assert logs == [folder / "a.ulg", folder / "b.ulg", csv_folder]
    assert [replay.log_name(p) for p in logs] == ["a", "b", "synthetic_csv"]


# ---------------------------------------------------------------- the command and its files


def _cli(args: list[str]):
    from click.testing import CliRunner
    from quadcap.cli import main

    return CliRunner().invoke(main, args)


def _config_file(data: dict, tmp_path: Path) -> Path:
    import yaml

    path = tmp_path / "replay.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_cli_replay_one_log_writes_hdf5_and_table(quad_step, tmp_path):
    import csv
    import json

    import h5py

    data, _, ulg, _ = quad_step
    out = tmp_path / "one.h5"
    result = _cli(["replay", str(ulg), "--config", str(_config_file(data, tmp_path)), "-o",
                   str(out), "--json"])  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert [e["rotor"] for e in summary["events"]] == [2]
    assert 0.0 <= summary["capability_min"] <= 1.0
    r = fmt.read(out)
    assert r.kind == "replay"
    np.testing.assert_allclose(r.time[0], summary["window"][0])
    for key in (fmt.MEASURED_X, fmt.ESTIMATE_X, fmt.ESTIMATE_D, fmt.ESTIMATE_K, fmt.COMMAND_F,
                fmt.P, fmt.RHO_EXACT, fmt.RHO_FIT, fmt.COMMAND_LOGGED):  # fmt: skip
        assert len(r.arrays[key]) == len(r.time), key
    assert r.attrs["log_sys_name"] == "PX4" and r.attrs["log_file"] == str(ulg)
    with h5py.File(out) as f:  # time is the dimension scale of the series
        assert f["estimate/k"].dims[0][0].name == "/time"
    rows = list(csv.DictReader((tmp_path / "one-events.csv").open()))
    assert [(r["status"], r["rotor"]) for r in rows] == [("ok", "2")]
    # An existing output is not replaced without --force.
    again = _cli(["replay", str(ulg), "--config", str(_config_file(data, tmp_path)), "-o",
                  str(out)])  # fmt: skip
    assert again.exit_code == 2 and "exists; pass --force" in again.output


def test_cli_many_logs_one_bad(quad_step, quad_healthy, tmp_path):
    """Three logs on two processes: a faulty one, a healthy one and a broken file. The broken
    one is reported (table row, stderr line, exit code 1) and the others are written."""
    import csv

    data, _, ulg, _ = quad_step
    healthy = tmp_path / "healthy.ulg"
    shutil.copy(quad_healthy[2], healthy)
    bad = tmp_path / "broken.ulg"
    bad.write_bytes(b"nothing like a ULog")
    folder = tmp_path / "out"
    folder.mkdir()
    config = str(_config_file(data, tmp_path))
    args = ["replay", str(ulg), str(healthy), str(bad), "--config", config, "-o", str(folder),
            "--workers", "2"]  # fmt: skip
    result = _cli(args)
    assert result.exit_code == 1
    assert "broken.ulg: not a readable ULog file" in result.output
    assert sorted(p.name for p in folder.iterdir()) == [
        "events.csv", "healthy.h5", "rotor-health.csv", "synthetic.h5"
    ]  # fmt: skip
    rows = list(csv.DictReader((folder / "events.csv").open()))
    assert [(Path(r["log"]).name, r["status"], r["rotor"]) for r in rows] == [
        ("synthetic.ulg", "ok", "2"),
        ("healthy.ulg", "ok", ""),
        ("broken.ulg", "error", ""),
    ]
    assert "not a readable ULog file" in rows[2]["error"]
    # The same file name twice would overwrite one result with the other: refused up front.
    twice = _cli(["replay", str(ulg), str(quad_healthy[2]), "--config", config, "-o",
                  str(tmp_path)])  # fmt: skip
    assert twice.exit_code == 2 and "two logs named 'synthetic'" in twice.output


def test_cli_bad_input_is_one_line_and_writes_nothing(quad_step, tmp_path):
    data, _, ulg, _ = quad_step
    config = str(_config_file(data, tmp_path))
    for args, message in (
        ([str(tmp_path / "missing.ulg")], "missing.ulg: no such file or folder"),
        ([str(ulg), "--start", "30", "--end", "20"], "--start: 30 s is not before --end (20 s)"),
        ([str(ulg), "--start", "500"], "--start: 500 s is at or after the log's end"),
    ):
        out = tmp_path / "x.h5"
        result = _cli(["replay", *args, "--config", config, "-o", str(out)])
        assert result.exit_code == 2, result.output
        assert result.output.startswith("quadcap: error: ") and message in result.output
        assert len(result.output.strip().splitlines()) == 1
        assert not out.exists() and not (tmp_path / "x-events.csv").exists()


def test_cli_replay_on_dask_matches_local(quad_step, local_cluster, tmp_path):
    data, _, ulg, csv_folder = quad_step
    config = parse_config(data)
    p = plan(config)
    logs = [ulg, csv_folder]
    done: dict[str, list[int]] = {"local": [], "pool": [], "dask": []}
    local = replay.replay_many(
        logs, p, [tmp_path / "a.h5", tmp_path / "b.h5"], workers=1, progress=done["local"].append
    )
    pooled = replay.replay_many(
        logs, p, [tmp_path / "e.h5", tmp_path / "f.h5"], workers=2, progress=done["pool"].append
    )
    remote = replay.replay_many(
        logs,
        p,
        [tmp_path / "c.h5", tmp_path / "d.h5"],
        scheduler=local_cluster.scheduler_address,
        progress=done["dask"].append,
    )
    for rows in (pooled, remote):
        assert [r["summary"]["events"] for r in local] == [r["summary"]["events"] for r in rows]
    assert done == {"local": [1, 1], "pool": [1, 1], "dask": [1, 1]}  # one step per log
    np.testing.assert_array_equal(
        fmt.read(tmp_path / "a.h5").arrays[fmt.ESTIMATE_K],
        fmt.read(tmp_path / "c.h5").arrays[fmt.ESTIMATE_K],
    )


def test_plot_of_a_replay_file(quad_step, tmp_path):
    data, _, ulg, _ = quad_step
    run = replay.replay(ulg, parse_config(data))
    out = tmp_path / "r.h5"
    replay.write_results(run, out)
    result = _cli(["plot", str(out), "-o", str(tmp_path / "r.png")])
    assert result.exit_code == 0, result.output
    from matplotlib.image import imread

    image = imread(tmp_path / "r.png")
    assert image.shape[0] > 500 and image.std() > 0.05  # drawn, not blank
    separate = _cli(["plot", str(out), "--separate", "-o", str(tmp_path / "s.png")])
    assert separate.exit_code == 2 and "a replay file has one figure" in separate.output
    # the figure shows the estimate its events come from, the other one for comparison
    from quadcap import plotting

    a = fmt.read(out).arrays
    shown = plotting.replay_series(fmt.read(out))
    assert shown.estimate == "smoothed"
    np.testing.assert_array_equal(shown.k, a[fmt.SMOOTHED_K])
    np.testing.assert_array_equal(shown.capability, a[fmt.SMOOTHED_P])
    np.testing.assert_array_equal(shown.rho_exact, a[fmt.SMOOTHED_RHO_EXACT])
    np.testing.assert_array_equal(shown.other_k, a[fmt.ESTIMATE_K])
    causal = tmp_path / "c.h5"
    replay.write_results(replay.replay(ulg, parse_config(data), causal=True), causal)
    shown = plotting.replay_series(fmt.read(causal))
    assert shown.estimate == "causal"
    np.testing.assert_array_equal(shown.k, fmt.read(causal).arrays[fmt.ESTIMATE_K])
    np.testing.assert_array_equal(shown.rho_fit, fmt.read(causal).arrays[fmt.RHO_FIT])
