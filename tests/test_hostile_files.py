"""Hostile results files, output names and inputs the robustness cases do not cover, as the real
`quadcap` command meets them (a subprocess): a damaged file for `plot`, `report` and `export`
(undecodable attributes, a compound or zero-row time axis, soft and external links, a replay
summary without the keys of its events table, wrong dtypes in epsilon and fit files), paths
too long for the system, an export folder that cannot be made, a pipe given as a log, an
integer YAML cannot convert. Each must be one line with exit code 2 (or the run must work),
no traceback or warning on stderr, and nothing left behind: no file, no folder.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from quadcap.schema import packaged_config

QUADCAP = [sys.executable, "-m", "quadcap"]
BOUND = 120.0  # s per run on a loaded machine (a refusal takes about a second idle)
MAX_LINE = 300
ROOT = os.geteuid() == 0


def quadcap(args: list[str], folder: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}  # warnings visible
    return subprocess.run(
        [*QUADCAP, *args], cwd=folder, capture_output=True, text=True,
        stdin=subprocess.DEVNULL, timeout=BOUND, env={**env, "COLUMNS": "200"},
    )  # fmt: skip


def one_line(proc: subprocess.CompletedProcess, expect: str, code: int = 2) -> str:
    lines = proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr[-2000:]
    assert proc.returncode == code, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("quadcap: error: "), proc.stderr[-2000:]
    # pytest-xdist's worker folder (popen-gwN/) in a temporary path is not the message's length
    assert expect in lines[0] and len(re.sub(r"popen-gw\d+/", "", lines[0])) <= MAX_LINE, lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def results_files(tmp_path_factory) -> dict[str, Path]:
    """A short simulation, a replay of a synthetic log, an epsilon and a fit file."""
    sys.path.insert(0, str(Path(__file__).parent))
    from quadcap import replay as rp
    from quadcap import scenario
    from quadcap.config import load_config, parse_config
    from quadcap.schema import read_yaml
    from synthetic_log import LogPlan, write_log

    folder = tmp_path_factory.mktemp("hostile")
    paper = read_yaml(packaged_config("paper.yaml"))
    paper["sim"]["duration"] = 0.3
    scenario.simulate(parse_config(paper), 1, output=folder / "sim.h5")
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = [{"rotor": 2, "step": {"at": 3.0, "to": 0.7}}]
    data["sim"]["duration"] = 6.0
    (folder / "px.yaml").write_text(yaml.safe_dump(data))
    ulg, _ = write_log(scenario.simulate(parse_config(data), seed=5), LogPlan(seed=2), folder)
    rp.write_results(rp.replay(ulg, load_config(folder / "px.yaml")), folder / "replay.h5")
    for args in (
        ["epsilon", "--trials", "200", "--rho", "0.5", "--seed", "1", "-o", "eps.h5"],
        ["fit-rho", "--samples", "10", "--steps", "3", "--seed", "1", "-o", "fit.h5"],
    ):
        done = quadcap([*args, "--quiet"], folder)
        assert done.returncode == 0, done.stderr
    return {
        "simulation": folder / "sim.h5",
        "replay": folder / "replay.h5",
        "epsilon": folder / "eps.h5",
        "fit": folder / "fit.h5",
        "log": ulg,
    }


def _flip_metadata(path: Path) -> None:
    """Bytes flipped among the first kilobytes (the superblock's neighbours: object headers
    and the root's attributes), leaving the superblock itself readable."""
    data = bytearray(path.read_bytes())
    rnd = random.Random(3)
    for _ in range(40):
        data[rnd.randrange(100, min(len(data), 6000))] ^= 0x5A
    path.write_bytes(bytes(data))


def _bad_group_table(path: Path) -> None:
    """Every symbol-table node's signature ("SNOD", the groups' tables in the layout h5py writes
    by default) spoilt: HDF5 then fails a group's lookup, which h5py raises as RuntimeError."""
    data = path.read_bytes()
    assert b"SNOD" in data
    path.write_bytes(data.replace(b"SNOD", b"XNOD"))


def _edit(change: Callable[[h5py.File], None]) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        with h5py.File(path, "r+") as f:
            change(f)

    return apply


def _swap(key: str, make: Callable[[h5py.File, str, tuple[int, ...]], Any]) -> Callable:
    def change(f: h5py.File) -> None:
        shape = f[key].shape
        del f[key]
        make(f, key, shape)

    return _edit(change)


def _compound(f: h5py.File, key: str, shape: tuple[int, ...]) -> None:
    f[key] = np.zeros(shape[:1], dtype=[("a", "f8"), ("b", "i4")])


def _zero_rows(f: h5py.File) -> None:
    n = f["time"].shape[0]
    names: list[str] = []
    f.visititems(lambda name, o: names.append(name) if isinstance(o, h5py.Dataset)
                 and o.ndim >= 1 and o.shape[0] == n else None)  # fmt: skip
    for name in names:
        shape, dtype = f[name].shape, f[name].dtype
        del f[name]
        f.create_dataset(name, shape=(0, *shape[1:]), dtype=dtype)


def _nan_time(f: h5py.File) -> None:
    f["time"][5:9] = np.nan


def _link(key: str, link: Any) -> Callable[[Path], None]:
    def change(f: h5py.File) -> None:
        del f[key]
        f[key] = link

    return _edit(change)


def _summary_without(key: str) -> Callable[[Path], None]:
    def change(f: h5py.File) -> None:
        summary = json.loads(f.attrs["summary"])
        del summary[key]
        f.attrs["summary"] = json.dumps(summary)

    return _edit(change)


DAMAGE: dict[str, tuple[str, Callable[[Path], None], str]] = {
    # (kind of file, damage, what the line says)
    "simulation-flipped-metadata": ("simulation", _flip_metadata, "damaged"),
    "replay-flipped-metadata": ("replay", _flip_metadata, "damaged"),
    "simulation-bad-group-table": ("simulation", _bad_group_table, "bad symbol table"),
    "replay-bad-group-table": ("replay", _bad_group_table, "bad symbol table"),
    "compound-time": ("simulation", _swap("time", _compound), "time"),
    "zero-rows": ("simulation", _edit(_zero_rows), "no rows"),
    "nan-time": ("simulation", _edit(_nan_time), "time is not finite at row 5"),
    "replay-nan-time": ("replay", _edit(_nan_time), "time is not finite at row 5"),
    "replay-zero-rows": ("replay", _edit(_zero_rows), "no rows"),
    "soft-link-loop": ("simulation", _link("truth/x", h5py.SoftLink("/truth/x")), "soft link"),
    "external-link": (
        "replay",
        _link("estimate/x", h5py.ExternalLink("/nonexistent.h5", "/x")),
        "another file",
    ),
    "replay-summary-no-control-lost": ("replay", _summary_without("control_lost"), "control_lost"),
    "replay-summary-no-estimate": ("replay", _summary_without("estimate"), "estimate"),
}


@pytest.mark.sampled(5)  # 45 processes: 9 by default, each command in turn
@pytest.mark.parametrize("command", ["plot", "report", "export"])
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_results_file_is_one_line(damage, command, results_files, tmp_path):
    kind, edit, expect = DAMAGE[damage]
    path = tmp_path / "d.h5"
    shutil.copy(results_files[kind], path)
    edit(path)
    args = {"plot": ["-o", "d.png"], "report": ["-o", "d.html"], "export": ["--csv", "csv"]}
    proc = quadcap([command, "d.h5", *args[command]], tmp_path)
    line = one_line(proc, "d.h5")
    assert "damaged" in line and expect in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.h5"]  # no figure, page or folder


@pytest.mark.sampled(3)  # group-epsilon and text-fit by default
@pytest.mark.parametrize(
    "kind, key", [("epsilon", "success"), ("fit", "samples/k")], ids=["epsilon", "fit"]
)
@pytest.mark.parametrize("how", ["group", "text"])
def test_report_checks_epsilon_and_fit_datasets(kind, key, how, results_files, tmp_path):
    path = tmp_path / "d.h5"
    shutil.copy(results_files[kind], path)
    with h5py.File(path, "r+") as f:
        shape = f[key].shape
        del f[key]
        if how == "group":
            f.create_group(key)
        else:
            f[key] = np.full(shape, b"abc", dtype="S3")
    line = one_line(quadcap(["report", "d.h5"], tmp_path), "d.h5")
    assert f"{key} is" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.h5"]


def test_report_of_values_beyond_float32_has_no_warning(results_files, tmp_path):
    """The page's traces are float32: a value beyond its range is drawn as inf, silently."""
    path = tmp_path / "big.h5"
    shutil.copy(results_files["replay"], path)
    with h5py.File(path, "r+") as f:
        k = f["estimate/k"][...]
        k[100:200] = 1e300
        f["estimate/k"][...] = k
    proc = quadcap(["report", "big.h5"], tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_integer_series_are_read_as_numbers(results_files, tmp_path):
    """An integer dataset (the layout allows any numbers) is read as float: the readers' NaN
    masks then need no cast that warns."""
    path = tmp_path / "int.h5"
    shutil.copy(results_files["replay"], path)
    with h5py.File(path, "r+") as f:
        shape = f["estimate/k"].shape
        del f["estimate/k"]
        f["estimate/k"] = np.zeros(shape, dtype=np.int8)
    for args in (["report", "int.h5"], ["plot", "int.h5"], ["export", "int.h5", "--csv", "c"]):
        proc = quadcap(args, tmp_path)
        assert proc.returncode == 0 and proc.stderr == "", (args, proc.stderr)


# ---- output names the system cannot take, and export's folder


TOO_LONG = "/".join(["d" * 200] * 25) + "/out"  # over PATH_MAX (4096 bytes)


@pytest.mark.sampled(2)
@pytest.mark.parametrize(
    "args, option",
    [
        (["simulate", "s.yaml", "-o", TOO_LONG + ".h5"], "-o/--output"),
        (["replay", "LOG", "--config", "px.yaml", "-o", "x" * 300 + ".h5"], "-o/--output"),
        (["replay", "LOG", "--config", "px.yaml", "-o", TOO_LONG + ".h5"], "-o/--output"),
        (["plot", "sim.h5", "-o", TOO_LONG + ".png"], "-o/--output"),
        (["export", "sim.h5", "--csv", "x" * 300], "--csv"),
        (["export", "sim.h5", "--csv", TOO_LONG], "--csv"),
        (["config", "copy", "paper", "x" * 300 + ".yaml"], "DEST"),
        (["config", "copy", "paper", TOO_LONG + ".yaml"], "DEST"),
    ],
    ids=[
        "simulate-path",
        "replay-name",
        "replay-path",
        "plot-path",
        "export-name",
        "export-path",
        "copy-name",
        "copy-path",
    ],  # fmt: skip
)
def test_a_name_too_long_is_one_line(args, option, results_files, tmp_path):
    shutil.copy(results_files["simulation"], tmp_path / "sim.h5")
    (tmp_path / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 0.1}\n")
    shutil.copy(results_files["log"].parent / "px.yaml", tmp_path / "px.yaml")
    args = [str(results_files["log"]) if a == "LOG" else a for a in args]
    line = one_line(quadcap(args, tmp_path), option)
    assert "too long" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["px.yaml", "s.yaml", "sim.h5"]


@pytest.fixture
def read_only(tmp_path):
    """A read-only tmpfs (root only): root passes access() there, the write still fails."""
    if not ROOT or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "ro"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k,ro", "tmpfs", str(folder)],
                             capture_output=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.decode(errors='replace')}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def test_an_export_folder_that_cannot_be_made_is_one_line(results_files, read_only, tmp_path):
    shutil.copy(results_files["simulation"], tmp_path / "sim.h5")
    one_line(quadcap(["export", "sim.h5", "--csv", "ro/csv"], tmp_path), "--csv")
    os.symlink("/nonexistent/target", tmp_path / "dangling")
    one_line(quadcap(["export", "sim.h5", "--csv", "dangling"], tmp_path), "--csv: dangling")


@pytest.fixture
def small_disk(tmp_path):
    if not ROOT or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "disk"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(folder)],
                             capture_output=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.decode(errors='replace')}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def test_export_to_a_full_disk_leaves_no_folder(results_files, small_disk):
    shutil.copy(results_files["replay"], small_disk / "r.h5")
    free = shutil.disk_usage(small_disk).free
    (small_disk / "filler").write_bytes(bytes(free - 8192))
    one_line(quadcap(["export", "r.h5", "--csv", "csv"], small_disk), "No space left", code=1)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler", "r.h5"]


def test_a_simulation_the_disk_cannot_hold_names_the_sizes(small_disk):
    """A full disk has a few kB free: the refusal says so in a unit that shows it."""
    (small_disk / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 0.3}\n")
    free = shutil.disk_usage(small_disk).free
    (small_disk / "filler").write_bytes(bytes(free - 8192))
    line = one_line(quadcap(["simulate", "s.yaml", "-o", "o.h5"], small_disk), "sim.duration")
    assert "0.00 GB" not in line and " kB" in line, line


# ---- inputs: a pipe as a log, an integer of more digits than Python converts


def test_a_pipe_given_as_a_log_is_refused_not_read(results_files, tmp_path):
    os.mkfifo(tmp_path / "p.ulg")  # opening it to read would wait for a writer forever
    config = str(results_files["log"].parent / "px.yaml")
    line = one_line(quadcap(["replay", "p.ulg", "--config", config, "-o", "r.h5"], tmp_path),
                    "p.ulg")  # fmt: skip
    assert "not a regular file" in line


@pytest.mark.parametrize(
    "args, name",
    [
        (["acai", "c.yaml"], "c.yaml"),  # a pipe: opening it waits for a writer
        (["acai", "/dev/urandom"], "/dev/urandom"),  # a device: reading it never ends
        (["simulate", "c.yaml", "-o", "o.h5"], "c.yaml"),
        (["plot", "p.h5"], "p.h5"),
        (["report", "p.h5"], "p.h5"),
        (["export", "p.h5", "--csv", "out"], "p.h5"),
    ],
    ids=["acai-pipe", "acai-device", "simulate-pipe", "plot-pipe", "report-pipe", "export-pipe"],
)
def test_a_config_or_results_file_that_is_not_a_file_is_refused_not_read(args, name, tmp_path):
    os.mkfifo(tmp_path / "c.yaml")
    os.mkfifo(tmp_path / "p.h5")
    line = one_line(quadcap(args, tmp_path), name)
    assert "not a regular file" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml", "p.h5"]


def test_an_empty_folder_as_a_log_is_a_short_line(results_files, tmp_path):
    (tmp_path / "empty").mkdir()
    config = str(results_files["log"].parent / "px.yaml")
    one_line(quadcap(["replay", "empty", "--config", config, "-o", "r.h5"], tmp_path), "empty")


@pytest.mark.parametrize("sign", ["", "-"])
def test_an_integer_of_thousands_of_digits_is_not_finite(sign, tmp_path):
    (tmp_path / "c.yaml").write_text(
        f"airframe: {{preset: paper}}\nsim: {{duration: {sign}{'9' * 5000}}}\n"
    )
    one_line(quadcap(["simulate", "c.yaml", "-o", "o.h5"], tmp_path), "sim.duration")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]


def test_an_interruption_is_exactly_one_line(tmp_path):
    """click prints an empty line for a KeyboardInterrupt before its Abort: the message must be
    the only line on stderr."""
    (tmp_path / "long.yaml").write_text(
        "airframe: {preset: paper}\nsim: {duration: 4000}\nassessment: {epsilon: 0.4, N: 4}\n"
    )
    proc = subprocess.Popen([*QUADCAP, "simulate", "long.yaml", "--quiet", "-o", "out.h5"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    deadline = time.monotonic() + BOUND
    while not any(p.name.startswith(".") for p in tmp_path.iterdir()):  # its temporary file
        assert time.monotonic() < deadline and proc.poll() is None, "no temporary file"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err == "quadcap: interrupted\n", repr(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.yaml"]


def test_nan_timestamps_in_a_csv_topic_are_named(results_files, tmp_path):
    """A block of NaN timestamps made an 'empty flight window ... to inf s ... step of nan s'."""
    log = tmp_path / "log"
    shutil.copytree(results_files["log"].parent / "synthetic_csv", log)
    path = next(log.glob("*vehicle_angular_velocity_0.csv"))
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    for i in range(400, 450):
        row = lines[i].split(",")
        row[names.index("timestamp")] = "nan"
        lines[i] = ",".join(row)
    path.write_text("\n".join(lines) + "\n")
    config = str(results_files["log"].parent / "px.yaml")
    line = one_line(quadcap(["replay", "log", "--config", config, "-o", "r.h5"], tmp_path),
                    "vehicle_angular_velocity_0.csv")  # fmt: skip
    assert "timestamp is not a number on line 401" in line, line


def test_a_gap_that_fits_in_memory_is_still_refused(results_files, tmp_path):
    """Every topic's clock jumps by 10^4 s halfway through a 6 s log: 2.5 million rows fit in
    memory, so the size guard let the replay hold the last samples for 10,000 s (54 s, 8 GB,
    a 1.8 GB file). A clock of many more rows than body-rate samples is refused."""
    log = tmp_path / "log"
    shutil.copytree(results_files["log"].parent / "synthetic_csv", log)
    for path in log.glob("*.csv"):
        lines = path.read_text().splitlines()
        names, rows = lines[0].split(","), [r.split(",") for r in lines[1:]]
        for r in rows[len(rows) // 2 :]:
            for j, name in enumerate(names):
                if name in ("timestamp", "timestamp_sample"):
                    r[j] = str(int(r[j]) + 10**10)
        path.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    config = str(results_files["log"].parent / "px.yaml")
    line = one_line(quadcap(["replay", "log", "--config", config, "-o", "r.h5"], tmp_path),
                    "rows a sample")  # fmt: skip
    assert "samples of vehicle_angular_velocity" in line and "--start/--end" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log"]


@pytest.mark.parametrize(
    "args, option",
    [
        (["simulate", "s.yaml", "-o", "run.html", "--report"], "--report"),
        (["simulate", "s.yaml", "-o", "run.ulg", "--ulog", "run.ulg"], "--ulog"),
        (
            ["fit-rho", "--samples", "10", "--steps", "3", "-o", "f.png", "--plot", "f.png"],
            "--plot",
        ),
        (["replay", "LOG", "--config", "px.yaml", "-o", "r.html", "--report"], "--report"),
    ],
    ids=["simulate-report", "simulate-ulog", "fit-rho-plot", "replay-report"],
)
def test_two_outputs_of_one_name_are_refused(args, option, results_files, tmp_path):
    """Both outputs were written under the one name, the later replacing the earlier (a lost
    result; simulate said 'wrote run.html' twice), or fit-rho blamed 'another program'."""
    (tmp_path / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 0.1}\n")
    shutil.copy(results_files["log"].parent / "px.yaml", tmp_path / "px.yaml")
    args = [str(results_files["log"]) if a == "LOG" else a for a in args]
    line = one_line(quadcap([*args, "--quiet"], tmp_path), option)
    assert "written twice" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["px.yaml", "s.yaml"]


@pytest.mark.parametrize(
    "args, name",
    [
        (["report", "in.h5", "-o", "in.h5"], "in.h5"),
        (["simulate", "s.yaml", "-o", "s.yaml", "--quiet"], "s.yaml"),
        (["replay", "l.ulg", "--config", "px.yaml", "-o", "l.ulg", "--quiet"], "l.ulg"),
        (["replay", "l.ulg", "--config", "px.yaml", "-o", "px.yaml", "--quiet"], "px.yaml"),
    ],
    ids=["report-results", "simulate-config", "replay-log", "replay-config"],
)
def test_an_output_never_replaces_an_input_even_forced(args, name, results_files, tmp_path):
    """With --force the output replaced the file the command had read: a results file by its
    own page, a flight log by its replay."""
    (tmp_path / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 0.1}\n")
    shutil.copy(results_files["log"].parent / "px.yaml", tmp_path / "px.yaml")
    shutil.copy(results_files["log"], tmp_path / "l.ulg")
    shutil.copy(results_files["simulation"], tmp_path / "in.h5")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    line = one_line(quadcap([*args, "--force"], tmp_path), name)
    assert "is an input of this command" in line and "--force" in line, line
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_an_output_name_ending_in_a_slash_is_not_a_file(tmp_path):
    """`-o new/` (a folder that does not exist) wrote a results file named new."""
    (tmp_path / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 0.1}\n")
    one_line(quadcap(["simulate", "s.yaml", "-o", "new/", "--quiet"], tmp_path), "new/")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


SWALLOWING = """
import os, signal, sys, time
from quadcap import plotting

plot_results = plotting.plot_results

def swallowing(*args, **kw):
    # As matplotlib's import of Axes3D under `except Exception` does when the signal lands in
    # a compiled module's import (an ImportError raised from the KeyboardInterrupt).
    try:
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(5)
    except KeyboardInterrupt as exc:
        try:
            raise ImportError("initialization failed") from exc
        except Exception:
            pass
    return plot_results(*args, **kw)

plotting.plot_results = swallowing
from quadcap.cli import main
sys.argv = ["quadcap", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("command", ["plot", "acai"])
def test_an_interruption_a_library_swallowed_still_ends_the_command(command, results_files,
                                                                     tmp_path):  # fmt: skip
    """A signal whose KeyboardInterrupt a library caught was lost: plot went on and wrote its
    figure (exit 0). It ends the command before anything is put in place, or at its end."""
    shutil.copy(results_files["simulation"], tmp_path / "sim.h5")
    if command == "acai":  # no output: the command's end acts on it
        script = SWALLOWING.replace("from quadcap import plotting", "from quadcap import cli")
        script = script.replace("plot_results = plotting.plot_results", "echo = cli.click.echo")
        script = script.replace("return plot_results(*args, **kw)", "return echo(*args, **kw)")
        script = script.replace("plotting.plot_results = swallowing", "cli.click.echo = swallowing")
        args = ["acai", "paper", "--failures", "none"]
    else:
        script, args = SWALLOWING, ["plot", "sim.h5", "-o", "p.png"]
    proc = subprocess.run([sys.executable, "-c", script, *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=BOUND)  # fmt: skip
    assert proc.returncode == 130 and proc.stderr == "quadcap: interrupted\n", proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.h5"]
