"""A newcomer's second hour: input checked before output on every command, the small
bugs it lists, summaries that tell the initial transient from a fault, and a simulated flight
written as a PX4 log that `quadcap replay` assesses and pyulog's own tools open."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from quadcap.cli import main
from quadcap.config import parse_config, reference_document
from quadcap.formats import ulog
from quadcap.schema import packaged_config, read_yaml

BIN = Path(sys.executable).parent


def run(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line_error(result, *parts: str) -> str:
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert "\n" not in line and line.startswith("quadcap: error: "), line
    for part in parts:
        assert part in line, line
    return line


# ---------------------------------------------------------------- input before output


def test_plot_of_a_config_says_not_a_results_file_before_the_existing_image(tmp_path):
    (tmp_path / "mine.yaml").write_text("airframe: {preset: octo}\n")
    (tmp_path / "mine.png").write_bytes(b"old")
    line = one_line_error(run("plot", tmp_path / "mine.yaml"), "RESULTS:")
    assert "exists" not in line
    assert (tmp_path / "mine.png").read_bytes() == b"old"


@pytest.fixture(scope="module")
def short_results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short")
    data = read_yaml(packaged_config("paper"))
    data["sim"]["duration"] = 0.2
    (folder / "short.yaml").write_text(yaml.safe_dump(data))
    result = run("simulate", folder / "short.yaml", "-o", folder / "short.h5", "-q")
    assert result.exit_code == 0, result.output
    return folder / "short.h5"


def test_plot_to_a_non_image_name_names_the_option(short_results, tmp_path):
    out = tmp_path / "x.h5"
    one_line_error(run("plot", short_results, "-o", out), "-o/--output: x.h5 is not an image")
    assert not out.exists()


def test_epsilon_option_range_before_the_existing_output(tmp_path):
    out = tmp_path / "e.h5"
    out.write_bytes(b"old")
    line = one_line_error(
        run("epsilon", "paper", "--tolerance", "1.5", "-o", out, "--trials", "10"), "--tolerance"
    )
    assert "exists" not in line
    one_line_error(run("epsilon", "paper", "--rho", "-1", "-o", out), "--rho")
    assert out.read_bytes() == b"old"


def test_fit_rho_options_before_the_existing_outputs(tmp_path):
    out, png = tmp_path / "f.h5", tmp_path / "f.png"
    out.write_bytes(b"old")
    png.write_bytes(b"old")
    args = ["fit-rho", "paper", "-o", out, "--plot", png]
    line = one_line_error(run(*args, "--k-range", "0.9", "0.1"), "--k-range")
    assert "exists" not in line
    one_line_error(run(*args[:-1], tmp_path / "f.h5x", "--force"), "--plot: f.h5x")


def test_simulate_ulog_name_is_checked_before_the_run(tmp_path):
    one_line_error(
        run("simulate", "paper", "-o", tmp_path / "a.h5", "--ulog", tmp_path / "a.csv"),
        "--ulog: a.csv is not a ULog file name",
    )
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------- small bugs


def test_reference_tables_keep_their_columns_and_write_yaml_booleans():
    """docs/config.md's tables: every row has its header's cells (a `|` inside a cell is
    escaped), and defaults read as YAML (`true`, not Python's `True`)."""
    columns = None
    for line in reference_document().splitlines():
        if not line.startswith("|"):
            columns = None
            continue
        cells = len(re.findall(r"(?<!\\)\|", line))
        if columns is None:
            columns = cells
        assert cells == columns, line
        assert not re.search(r"\| (True|False) \|", line), line
    row = next(ln for ln in reference_document().splitlines() if ln.startswith("| `from_log`"))
    assert "| true \\| false |  | true |" in row


def test_summary_prints_the_airframe_name_as_given(tmp_path):
    """`name: my-250-quad` is printed as written (the bytes are lowercase; a viewer that
    capitalises a line's first letter shows `My-250-quad`)."""
    path = tmp_path / "my.yaml"
    path.write_text("airframe: {preset: quad-x, name: my-250-quad}\nsim: {duration: 0.1}\n")
    result = run("simulate", path, "-o", tmp_path / "my.h5", "-q")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("my-250-quad: 0.100 s simulated")
    assert run("acai", path).output.startswith("my-250-quad: 4 rotors")


# ---------------------------------------------------------------- clear summaries


def _summary(tmp_path, faults, duration=3.0, initial=None):
    data = {"airframe": {"preset": "quad-x"}, "sim": {"duration": duration, "seed": 3}}
    if initial is not None:
        data["sim"]["initial_state"] = initial
    if faults:
        data["faults"] = faults
    data["assessment"] = {"epsilon": 0.4}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    result = run("simulate", path, "-o", tmp_path / "s.h5", "-q", "--force")
    assert result.exit_code == 0, result.output
    return result.output


def test_no_fault_summary_says_p_zero_was_the_initial_transient(tmp_path):
    out = _summary(tmp_path, [])
    transient = re.search(r"P = 0 at the start\s+until (\d+\.\d+) s \(initial transient", out)
    assert transient is not None and 0.0 < float(transient[1]) < 2.0, out
    assert "before any fault" in out
    assert re.search(r"P first reaches 0\s+never \(no fault; after the initial transient\)", out)
    assert "0.000 s" not in out.split("P first reaches 0")[1].splitlines()[0]


def test_fault_summary_separates_the_transient_from_the_fault(tmp_path):
    out = _summary(tmp_path, [{"rotor": 1, "step": {"at": 2.0, "to": 0.0}}], duration=4.0)
    p_zero = re.search(r"P first reaches 0\s+(\d+\.\d+) s \(after the fault onset and after", out)
    assert p_zero is not None and float(p_zero[1]) >= 2.0, out
    level = _summary(tmp_path, [], initial={"phi": 0.0, "theta": 0.0, "psi": 0.0, "h": 10.0})
    assert "P = 0 at the start" not in level
    assert re.search(r"P first reaches 0\s+never \(no fault\)", level)


def test_summary_reports_n_and_whether_it_is_the_default(tmp_path):
    assert "rho_T, T = 0.8 s, N = 8 (the default for this rotor count)" in _summary(tmp_path, [])


def test_transient_end_needs_p_to_stay_above_zero():
    """A flicker of P above 0 inside the transient does not end it; stretches split anywhere
    give the same answer."""
    from quadcap.scenario import TRANSIENT_HOLD, Summary

    time = np.arange(0, 1.0, 0.001)
    p = np.zeros_like(time)
    p[(time >= 0.3) & (time < 0.302)] = 0.5  # a flicker
    p[time >= 0.5] = 0.5
    for cut in (1, 301, 499, 600):
        summary = Summary.__new__(Summary)
        summary.transient, summary.rise, summary.last_time = None, None, None
        for a, b in ((0, cut), (cut, len(time))):
            summary._find_transient_end(time[a:b], p[a:b])
            summary.last_time = time[b - 1]
        assert summary.transient == pytest.approx(0.5), cut
    assert TRANSIENT_HOLD > 0.002


# ---------------------------------------------------------------- simulated flights as PX4 logs


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """`quadcap simulate px4-quadx --ulog` (rotor 2 steps to 0.7 at 8 s) and its replay."""
    folder = tmp_path_factory.mktemp("flight")
    sim = run("simulate", "px4-quadx", "-o", folder / "sim.h5", "--ulog", folder / "f.ulg", "-q")
    assert sim.exit_code == 0, sim.output
    assert f"wrote {folder / 'f.ulg'}" in sim.output
    return folder


def test_simulated_flight_opens_in_pyulog_tools(flight):
    info = subprocess.run(
        [BIN / "ulog_info", flight / "f.ulg"], capture_output=True, text=True, check=True
    ).stdout
    for topic in (
        "vehicle_attitude",
        "vehicle_angular_velocity",
        "vehicle_local_position",
        "actuator_outputs",
        "vehicle_land_detected",
    ):
        assert topic in info
    messages = subprocess.run(
        [BIN / "ulog_messages", flight / "f.ulg"], capture_output=True, text=True, check=True
    ).stdout
    assert "WARNING: quadcap simulated fault: rotor 2 (motor output 2)" in messages
    assert "0:00:28" in messages  # at the onset: 8 s of the run, 20 s after boot
    out = flight / "csv"
    out.mkdir()
    subprocess.run([BIN / "ulog2csv", "-o", out, flight / "f.ulg"], check=True)
    assert (out / "f_actuator_outputs_0.csv").exists()


def test_replay_of_the_simulated_flight_finds_the_fault_on_its_rotor(flight):
    for log in (flight / "f.ulg",):
        out = flight / f"{log.stem}-replay.h5"
        result = run("replay", log, "--config", "px4-quadx", "-o", out, "-q")
        assert result.exit_code == 0, result.output
        with open(out.with_name(f"{out.stem}-events.csv")) as f:
            events = list(csv.DictReader(f))
        assert [e["rotor"] for e in events] == ["2"]
        onset = float(events[0]["onset_s"]) - ulog.BOOT_OFFSET
        assert 7.9 <= onset <= 8.3
        assert float(events[0]["health_low"]) <= 0.7 <= float(events[0]["health_high"])


def test_flight_log_follows_the_config_motor_order_and_thrust_model(tmp_path):
    """Output j carries rotor motors[j]; a thr_mdl_fac config logs normalised actuator_motors
    that the replay turns back into the commanded thrust."""
    from pyulog import ULog

    data = read_yaml(packaged_config("px4-quadx"))
    data["sim"]["duration"] = 2.0
    data["log"]["motors"] = [3, 1, 4, 2]
    data["log"]["thrust"] = {"model": "thr_mdl_fac", "fac": 0.4}
    data["faults"] = [{"rotor": 4, "step": {"at": 1.0, "to": 0.5}}]
    config = parse_config(data)
    from quadcap import scenario

    sim = scenario.simulate(config, seed=5)
    path = scenario.write_flight_log(sim, tmp_path / "o.ulg")
    log = ULog(str(path))
    motors = log.get_dataset("actuator_motors").data
    params = log.initial_parameters
    assert params["THR_MDL_FAC"] == pytest.approx(0.4)
    stamp = motors["timestamp"] * 1e-6 - ulog.BOOT_OFFSET
    r = sim.result
    f_c = np.asarray(r.f_c)
    idx = np.clip(np.searchsorted(np.asarray(r.time), stamp, side="right") - 1, 0, None)
    for j, rotor in enumerate(config.log.motors):
        s = motors[f"control[{j}]"]
        f = config.airframe.f_max[rotor - 1] * ((1 - 0.4) * s + 0.4 * s**2)
        np.testing.assert_allclose(f, f_c[idx, rotor - 1], rtol=1e-5, atol=1e-5)
    (message,) = log.logged_messages
    assert "rotor 4 (motor output 3)" in message.message


def test_replay_start_beyond_the_log_names_the_option_and_the_span(flight):
    line = one_line_error(
        run(
            "replay",
            flight / "f.ulg",
            "--config",
            "px4-quadx",
            "--start",
            "300",
            "-o",
            flight / "late.h5",
        ),
    )
    assert "--start: 300 s is at or after the log's end" in line and "overlap from" in line


def test_folder_of_ulog2csv_folders_says_pass_each_folder(flight, tmp_path):
    outer = tmp_path / "many"
    for name in ("a", "b"):
        (outer / name).mkdir(parents=True)
        subprocess.run([BIN / "ulog2csv", "-o", outer / name, flight / "f.ulg"], check=True)
    result = run("replay", outer, "--config", "px4-quadx", "-o", tmp_path / "o.h5")
    assert "a folder of 2 ulog2csv folders, not one log's; pass each folder" in result.output


def test_xarray_selection_carries_its_column_unit(short_results):
    """After `.sel(state="h")` the series still has the whole row's `units` attribute (an
    attribute cannot follow a selection) but its `state_units` coordinate is that column's."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_datatree(short_results, engine="h5netcdf") as tree:
        x = tree["truth"]["x"]
        assert x.sel(state="h").state_units.item() == "m"
        assert list(x.state_units.values) == ["rad"] * 3 + ["m"] + ["rad/s"] * 3 + ["m/s"]
        d = tree["estimate"]["d"]
        assert d.sel(channel="d_T").channel_units.item() == "N"
        assert tree["estimate"]["x"].sel(state="v_h").state_units.item() == "m/s"


def test_replay_window_options_before_the_existing_output(flight):
    out = flight / "kept.h5"
    out.write_bytes(b"old")
    args = ["replay", flight / "f.ulg", "--config", "px4-quadx", "-o", out]
    line = one_line_error(run(*args, "--start", "30", "--end", "25"), "--start: 30 s is not before")
    assert "exists" not in line
    one_line_error(run(*args, "--end", "-1"), "--end")
    assert out.read_bytes() == b"old"
