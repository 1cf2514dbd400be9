"""`quadcap report`, `replay/simulate --report` and `quadcap export`: the pages' content against
the results files they come from, the fleet table, bad input, the CSV export read back against
the HDF5 arrays, the envelope decimation against a NumPy reference, and every kind of page
loaded from file:// in headless Chromium (no console error, every plot drawn, nothing fetched
from the network, readable at 1366x768)."""

from __future__ import annotations

import csv
import html
import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from quadcap.config import parse_config
from quadcap.formats import simulation as sim
from quadcap.replay import HEIGHT_SHOWN
from quadcap.scenario import simulate
from quadcap.schema import packaged_config, read_yaml
from synthetic_log import LogPlan, write_log

DATA = Path(__file__).resolve().parents[1].parent / "shared/data"
SHARED_LOG = DATA / "px4-quadx-rotor-faults"
RFLYMAD_LOG = DATA / "rflymad-hil-motor-failure/TestCase_1_2000000000.ulg"
REPLAY_PANELS = 8  # health, P, rho_hat, commands, altitude, climb rate, attitude, body rates
MODE_PANEL = 1  # flight modes and arming, where the log has vehicle_status
SIMULATION_PANELS = 11  # 8 states (fig. 3), k, rho, P (fig. 4)
EVENT_Z = 2.5  # the replays' log.events.z: not the default 3, so that the page must read it


def _cli(args: list[str]):
    from click.testing import CliRunner
    from quadcap.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Results of every kind: a replay of a synthetic log with a step fault of rotor 2 (with
    --report), a healthy one, a short paper simulation (--report), an epsilon and a fit file."""
    folder = tmp_path_factory.mktemp("report")
    data = read_yaml(packaged_config("px4-quadx"))
    data["sim"]["duration"] = 14.0
    data.setdefault("log", {}).setdefault("events", {})["z"] = EVENT_Z
    config = folder / "replay.yaml"
    paths = {}
    for name, faults, seed in (
        ("step", [{"rotor": 2, "step": {"at": 6.0, "to": 0.7}}], 5),
        ("healthy", [], 6),
    ):
        run_data = dict(data, faults=faults)
        config.write_text(yaml.safe_dump(run_data))
        ulg, _ = write_log(
            simulate(parse_config(run_data), seed=seed), LogPlan(seed=2), folder / name, name
        )
        out = folder / f"{name}.h5"
        result = _cli(["replay", ulg, "--config", config, "-o", out, "--report"])
        assert result.exit_code == 0, result.output
        paths[name] = out
    paper = read_yaml(packaged_config("paper"))
    paper["sim"]["duration"] = 3.0
    (folder / "paper.yaml").write_text(yaml.safe_dump(paper))
    paths["simulation"] = folder / "paper.h5"
    result = _cli(["simulate", folder / "paper.yaml", "-o", paths["simulation"], "--seed", 1,
                   "--report"])  # fmt: skip
    assert result.exit_code == 0, result.output
    paths["epsilon"] = folder / "eps.h5"
    result = _cli(["epsilon", "--trials", 40, "--seed", 1, "-o", paths["epsilon"], "-q"])
    assert result.exit_code == 0, result.output
    paths["fit"] = folder / "fit.h5"
    result = _cli(["fit-rho", "--samples", 20, "--seed", 1, "-o", paths["fit"], "-q"])
    assert result.exit_code == 0, result.output
    return paths


def _summary(path: Path) -> dict:
    with h5py.File(path) as f:
        return json.loads(f.attrs["summary"])


def _cells(page: str, table: int = 0) -> list[list[str]]:
    """The body cells (text) of the page's `table`-th HTML table."""
    body = re.findall(r"<tbody>(.*?)</tbody>", page, re.S)[table]
    rows = re.findall(r"<tr>(.*?)</tr>", body, re.S)
    return [
        [html.unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<td[^>]*>(.*?)</td>", r)]
        for r in rows
    ]


def _header_rows(page: str) -> dict[str, str]:
    """The page header's rows (text)."""
    pairs = re.findall(r"<dt>(.*?)</dt><dd>(.*?)</dd>", page, re.S)
    return {html.unescape(k): html.unescape(v) for k, v in pairs}


def _events(page: str) -> list[dict[str, str]]:
    """The events table's rows (text) by column header."""
    table = re.search(r"<h2>Fault events</h2><table[^>]*>(.*?)</table>", page, re.S)
    assert table is not None, "no events table"
    head = [html.unescape(h) for h in re.findall(r"<th(?: [^>]*)?>(.*?)</th>", table[1])]
    return [dict(zip(head, row, strict=True)) for row in _cells(table[1])]


def _cli_lines(output: str) -> dict[str, str]:
    """The CLI summary's header lines ("  label   value"): value by label."""
    pairs = (re.match(r"^  (\S.*?)\s{2,}(\S.*)$", line) for line in output.splitlines())
    return {m[1]: m[2] for m in pairs if m}


def _titles(page: str) -> list[str]:
    """The texts (titles) of the page's Bokeh models, decoded from the embedded document (a
    JavaScript string of HTML-escaped JSON: its backslashes doubled)."""
    raw = re.findall(r'"text":"((?:[^"\\]|\\.)*)"', page)
    return [html.unescape(json.loads(f'"{t.replace(chr(92) * 2, chr(92))}"')) for t in raw]


def _figures(page: str) -> int:
    """Bokeh figures in the page's embedded document."""
    return page.count('"name":"Figure"')


# Attributes and CSS that would load something: a self-contained page has none with http(s).
# (BokehJS itself, inlined, names a MathJax CDN it would fetch for TeX labels: the page has none,
# and the browser test sees that nothing is fetched.)
REMOTE = re.compile(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//|url\(\s*["']?https?:|@import""")


def _offline(page: str) -> bool:
    """No remote resource in the page's markup, no script loaded from a file, no TeX."""
    markup = re.sub(r"<script[^>]*>.*?</script>", "<script></script>", page, flags=re.S)
    documents = re.findall(r'<script type="application/json"[^>]*>(.*?)</script>', page, re.S)
    tex = any(d in doc for doc in documents for d in ("$$", "\\[", "\\("))
    return not REMOTE.search(markup) and "<script src" not in markup and not tex


# ---------------------------------------------------------------- the envelope


@pytest.mark.parametrize("n, spans", [(10, 8), (1000, 7), (12345, 100)])
def test_envelope_rows_keep_each_span_extremes(n, spans):
    """Every span's minimum and maximum row of every column, the first and the last row
    (reference: a loop over the spans in NumPy), and no more than the envelope's rows."""
    rng = np.random.default_rng(n)
    values = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    values[n // 3, 1] = np.nan
    rows = sim.envelope_rows(values, spans)
    assert np.all(np.diff(rows) > 0)
    if n <= 2 * spans:
        assert rows.tolist() == list(range(n))
        return
    span = -(-n // spans)
    kept = set(rows.tolist())
    assert {0, n - 1} <= kept
    for a in range(0, n, span):
        block = values[a : a + span]
        for j in range(values.shape[1]):
            col = block[:, j]
            if np.isnan(col).any():
                assert a + int(np.argmax(np.isnan(col))) in kept
            assert a + int(np.nanargmin(col)) in kept and a + int(np.nanargmax(col)) in kept
    assert len(rows) <= 2 * values.shape[1] * spans + 3 * spans + 2


# ---------------------------------------------------------------- the pages


def _events_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.with_name(f"{path.stem}-events.csv").open()))


def test_replay_page_header_events_and_panels(runs):
    path = runs["step"]
    page = path.with_suffix(".html").read_text()
    s = _summary(path)
    with h5py.File(path) as f:  # the ULog's first timestamp: 0, the log clock's
        assert f.attrs["log_start_timestamp_us"] == 0
    assert [row[0] for row in _cells(page)] == ["2"]
    header = _header_rows(page)
    assert header["times on this page"].startswith("s of the log clock, as the CLI summary")
    scale = s["thrust_scale"]
    lo, hi = scale["window"]
    assert header["thrust scale"] == f"{scale['scale']:.3f}, {scale['source']} {lo:.1f}-{hi:.1f} s"
    assert header["estimate shown"] == "smoothed (solid; causal dashed)"
    assert header["control lost"] == "no" and s["control_lost"] is None
    assert _figures(page) == REPLAY_PANELS
    # the synthetic log has no set-points, no vehicle_status and no multirotor_motor_limits
    assert "The log has no set-points" in page and "The log has no vehicle_status" in page
    assert "the log has no multirotor_motor_limits" in page
    assert _offline(page)
    assert page.count("<script") >= 2 and "Bokeh" in page  # BokehJS inlined, then the plots


@pytest.mark.parametrize("start_us", [3_210_000, 0, None])
def test_replay_page_times_say_their_clock(runs, tmp_path, start_us):
    """The panels are on the log's-start clock (Flight Review's); every time in the header
    and the events table gives the log clock too, the CLI's and the events CSV's (once, where
    the two clocks are one: the log starts at 0 of it, or has no start timestamp)."""
    path = tmp_path / "clock.h5"
    shutil.copy(runs["step"], path)
    shutil.copy(runs["step"].with_name("step-events.csv"), tmp_path / "clock-events.csv")
    with h5py.File(path, "a") as f:
        if start_us is None:
            del f.attrs["log_start_timestamp_us"]
        else:
            f.attrs["log_start_timestamp_us"] = start_us
    assert _cli(["report", path]).exit_code == 0
    page = path.with_suffix(".html").read_text()
    s = _summary(path)
    start = (start_us or 0) / 1e6

    def at(t: float) -> str:
        return f"{t - start:.2f} s (log clock {t:.2f} s)" if start else f"{t:.2f} s"

    def times(t: float | None) -> list[str]:
        if t is None:
            return ["", ""] if start else [""]
        return [f"{t - start:.2f}", f"{t:.2f}"] if start else [f"{t:.2f}"]

    def bottom(e: dict) -> str:
        low = e["lowest"]
        return (
            f"to {low['h']:.1f} m at {at(low['time'])}, sinking at up to {e['sink_rate']:.1f} m/s"
            if e["height_lost"] >= HEIGHT_SHOWN
            else ""
        )

    expected = [
        [
            str(e["rotor"]),
            *times(e["onset"]),
            *times(e["detected"]),
            *times(e["end"]),
            f"{e['health']:.2f} [{e['health_low']:.2f}, {e['health_high']:.2f}]",
            e["ended"],
            f"{e['height_lost']:.1f}",
            bottom(e),
        ]
        for e in s["events"]
    ]
    cells = _cells(page)
    assert cells == expected and len(cells) == 1
    # the onsets in log clock are the events CSV's
    assert [(r["rotor"], f"{float(r['onset_s']):.2f}") for r in _events_csv(path)] == [
        (row[0], row[2 if start else 1]) for row in cells
    ]
    assert ("<th>onset, log clock (s)</th>" in page) == bool(start)
    header = _header_rows(page)
    clock = header["times on this page"]
    if start:
        assert clock.startswith(
            f"s from the log's start (its first timestamp, log clock {start:.2f} s)"
        )
    else:
        assert clock.startswith("s of the log clock") and ("no start timestamp" in clock) == (
            start_us is None
        )
    w = s["window"]
    span = f"{w[0] - start:.2f}-{w[1] - start:.2f} s"
    span += f" (log clock {w[0]:.2f}-{w[1]:.2f} s)" if start else ""
    assert header["flight window"] == f"{span}, {w[1] - w[0]:.1f} s ({s['window_source']})"
    assert header["capability P min"].startswith(
        f"{s['capability_min']:.3f} at {at(s['capability_min_time'])}: "
    )
    landed = s["touchdown"]
    assert header["touch-down"] == (
        f"at {at(landed)}" if landed is not None else "none at the window's end"
    )
    axis = "t (s from the log's start)" if start else "t (s of the log clock)"
    assert f'"axis_label":"{axis}' in html.unescape(page)


def test_health_band_is_the_events_interval(runs):
    """The health panel's band is k_hat -+ z sigma with the event rule's z (the file's
    log.events.z) and sigma with the log's healthy scatter (a NumPy reference): over an
    event its median half-width is the half-width of the event's interval."""
    from quadcap import report
    from quadcap.formats import replay as replay_format

    r = replay_format.read(runs["step"])
    k, k_std = r.arrays["smoothed/k"], r.arrays["smoothed/k_std"]
    lo, hi, scatter = report.health_band(k, k_std, EVENT_Z)
    loss = (1.0 - k)[np.isfinite(k)]
    assert scatter == pytest.approx(np.quantile(loss, 0.75) / 0.674, rel=1e-12)
    half = EVENT_Z * np.sqrt(k_std**2 + scatter**2)
    np.testing.assert_allclose(lo, np.clip(k - half, 0, 1))
    np.testing.assert_allclose(hi, np.clip(k + half, 0, 1))
    events = r.summary["events"]
    assert events and all(0 < e["health_low"] and e["health_high"] < 1 for e in events)
    for e in events:
        end = e["end"] if e["end"] is not None else r.time[-1]
        rows = (r.time >= e["onset"]) & (r.time <= end)
        band = np.nanmedian(half[rows, e["rotor"] - 1])
        assert band == pytest.approx(e["health_high"] - e["health"], rel=0.05)
    page = runs["step"].with_suffix(".html").read_text()
    assert any(f"±{EVENT_Z:g}σ band as in the events' intervals" in t for t in _titles(page))
    assert f"Health band: k̂ ± {EVENT_Z:g}σ (log.events.z)" in html.unescape(page)


def test_replay_page_says_the_measurement_noise_from_the_log(runs, tmp_path):
    """A config without estimator.R: the replay takes R from the log, and the page's header
    says so in the CLI summary's words (and the rho_hat line too); with R given, no such
    row."""
    data = read_yaml(packaged_config("px4-quadx"))
    del data["estimator"]["R"]
    config = tmp_path / "noise.yaml"
    config.write_text(yaml.safe_dump(data))
    ulg = next((runs["step"].parent / "step").glob("*.ulg"))
    out = tmp_path / "noise.h5"
    result = _cli(["replay", ulg, "--config", config, "-o", out, "--report"])
    assert result.exit_code == 0, result.output
    s, printed = _summary(out), _cli_lines(result.output)
    assert s["measurement_noise"]["source"] == "log"
    header = _header_rows(out.with_suffix(".html").read_text())
    assert header["measurement noise (sd)"] == printed["measurement noise (sd)"]
    sd = ", ".join(f"{v:.2g}" for v in np.sqrt(s["measurement_noise"]["R"]))
    assert header["measurement noise (sd)"] == f"from the log: {sd}"
    assert header["rho_hat (exact) min"] == printed["rho_hat (exact) min"]
    assert header["rho_hat (exact) min"] == f"{s['rho_hat_exact_min']:.4f}"
    assert _summary(runs["step"])["measurement_noise"]["source"] == "config"
    assert "measurement noise (sd)" not in _header_rows(
        runs["step"].with_suffix(".html").read_text()
    )


def test_replay_page_of_an_older_file_leaves_the_new_cells_blank(runs, tmp_path):
    """A results file from before height_lost, detected and measurement_noise: blank cells
    and no noise row, not an error."""
    path = tmp_path / "old.h5"
    shutil.copy(runs["step"], path)
    with h5py.File(path, "a") as f:
        s = json.loads(f.attrs["summary"])
        for e in s["events"]:
            for key in ("height_lost", "lowest", "sink_rate", "detected"):
                del e[key]
        del s["measurement_noise"]
        f.attrs["summary"] = json.dumps(s)
    result = _cli(["report", path])
    assert result.exit_code == 0, result.output
    page = path.with_suffix(".html").read_text()
    rows = _events(page)
    assert [r["rotor"] for r in rows] == [str(e["rotor"]) for e in s["events"]] == ["2"]
    assert all(r["height lost (m)"] == r["detected (s)"] == "" for r in rows)
    header = _header_rows(page)
    assert "measurement noise (sd)" not in header
    assert header["rho_hat (exact) min"] == f"{s['rho_hat_exact_min']:.4f}"


@pytest.mark.shared_data(
    "px4-quadx-rotor-faults", "rflymad-hil-motor-failure/TestCase_1_2000000000.ulg"
)
@pytest.mark.parametrize("log, config", [(SHARED_LOG, "px4-quadx"), (RFLYMAD_LOG, "rflymad-hil")])
def test_real_log_page_has_the_cli_summary_height_lost_and_detected(tmp_path, log, config):
    """The events table's height lost, where it bottomed out and detected, and the header's
    rho_hat line, against the summary and the CLI's own lines (the shared log: two events
    lose 48.1 m; RflyMAD's page is on the log's-start clock)."""
    out = tmp_path / "real.h5"
    result = _cli(["replay", log, "--config", config, "-o", out, "--report"])
    assert result.exit_code == 0, result.output
    page = out.with_suffix(".html").read_text()
    s, printed = _summary(out), _cli_lines(result.output)
    header = _header_rows(page)
    assert header["rho_hat (exact) min"] == printed["rho_hat (exact) min"]
    assert header["rho_hat (exact) min"] == f"{s['rho_hat_exact_min']:.4f}"
    assert s["measurement_noise"]["source"] == "config"
    assert "measurement noise (sd)" not in header and "measurement noise (sd)" not in printed
    with h5py.File(out) as f:  # the shared log (a CSV folder) has no start timestamp
        start_us = f.attrs.get("log_start_timestamp_us")
    start = float(start_us) / 1e6 if isinstance(start_us, np.integer) else 0.0
    assert (start > 0) == (config == "rflymad-hil")
    # the CLI's "height lost" lines, each after its event's line
    lost_lines = [
        line.strip() for line in result.output.splitlines() if line.startswith("    height lost")
    ]

    def check(rows: list[dict[str, str]], start: float) -> list[str]:
        """The events' cells against the summary; the CLI's height lines they make."""
        assert len(rows) == len(s["events"]) > 0
        bottom = next(k for k in rows[0] if k.startswith("bottomed out"))
        shown = []
        for row, e in zip(rows, s["events"], strict=True):
            assert row["rotor"] == str(e["rotor"])
            assert row["height lost (m)"] == f"{e['height_lost']:.1f}"
            assert row["detected (s)"] == f"{e['detected'] - start:.2f}"
            if start:
                assert row["detected, log clock (s)"] == f"{e['detected']:.2f}"
            if e["height_lost"] < HEIGHT_SHOWN:
                assert row[bottom] == ""
                continue
            low = e["lowest"]
            assert row[bottom] == (
                f"to {low['h']:.1f} m at {low['time'] - start:.2f} s"
                + (f" (log clock {low['time']:.2f} s)" if start else "")
                + f", sinking at up to {e['sink_rate']:.1f} m/s"
            )
            shown.append(f"height lost {row['height lost (m)']} m, {row[bottom]}")
        return shown

    shown = check(_events(page), start)
    if config == "px4-quadx":  # on the log clock: the CLI's words exactly
        assert shown == lost_lines and len(shown) == 2 and "height lost 48.1 m" in shown[0]
        # on a log's-start clock, the log clock beside where it bottomed out
        with h5py.File(out, "a") as f:
            f.attrs["log_start_timestamp_us"] = 3_210_000
        assert _cli(["report", out, "--force"]).exit_code == 0
        assert len(check(_events(out.with_suffix(".html").read_text()), 3.21)) == 2
    else:
        assert shown == lost_lines == []
    # what detected means, for the smoothed estimate: not an on-board reaction time
    assert s["estimate"] == "smoothed"
    note = "has seen the whole log, so this is not an on-board reaction time"
    assert note in html.unescape(page)
    assert re.search(r"<th title='[^']*whole log[^']*'>detected \(s\)</th>", page)


def test_simulation_epsilon_and_fit_pages(runs, tmp_path):
    page = runs["simulation"].with_suffix(".html").read_text()
    s = _summary(runs["simulation"])
    assert ["fault_onset", f"{s['fault_onset']:.3f}"] in _cells(page)  # as the CLI prints it
    assert _figures(page) == SIMULATION_PANELS
    out = tmp_path / "eps.html"
    assert _cli(["report", runs["epsilon"], "-o", out]).exit_code == 0
    page = out.read_text()
    eps = _summary(runs["epsilon"])
    assert ["epsilon", f"{eps['epsilon']:.4g}"] in _cells(page)
    assert f"success ({eps['successes']})" in page and _figures(page) == 1
    out = tmp_path / "fit.html"
    assert _cli(["report", runs["fit"], "-o", out]).exit_code == 0
    page = out.read_text()
    with h5py.File(runs["fit"]) as f:
        r2 = {name: g.attrs["r2"] for name, g in f["fits"].items()}
    rows = {row[0]: row for row in _cells(page)}
    assert set(rows) == set(r2)
    for name, value in r2.items():
        assert rows[name][3] == f"{value:.4f}"
    assert _offline(page)


def test_fleet_page_links_every_page(runs, tmp_path):
    files = [runs["step"], runs["healthy"], runs["simulation"]]
    out = tmp_path / "fleet.html"
    result = _cli(["report", *files, "-o", out])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fleet.html",
        "healthy.html",
        "paper.html",
        "step.html",
    ]
    page = out.read_text()
    links = re.findall(r"<a href='([^']+)'>", page)
    assert links == ["step.html", "healthy.html", "paper.html"]
    rows = _cells(page)
    for row, path in zip(rows[:2], files[:2], strict=True):
        s = _summary(path)
        events = s["events"]
        assert row[2] == s["estimate"] == "smoothed"
        assert row[3] == f"{s['window'][1] - s['window'][0]:.1f}"
        assert row[4] == str(len(events))
        worst = min(events, key=lambda e: e["health"]) if events else None
        assert row[5] == (str(worst["rotor"]) if worst else "")
        assert row[7] == f"{s['capability_min']:.3f}"
    assert rows[1][4] == "0" and rows[2][1] == "simulation" and rows[2][2] == ""
    # Again without --force: refused, nothing changed.
    before = out.read_bytes()
    again = _cli(["report", *files, "-o", out])
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    assert out.read_bytes() == before


def test_replay_report_of_several_logs_lists_the_failed_one(runs, tmp_path):
    ulg = next((runs["step"].parent / "step").glob("*.ulg"))
    bad = tmp_path / "broken.ulg"
    bad.write_bytes(b"nothing like a ULog")
    folder = tmp_path / "out"
    folder.mkdir()
    config = tmp_path / "replay.yaml"  # any px4-quadx config reads the log
    config.write_text(yaml.safe_dump(read_yaml(packaged_config("px4-quadx"))))
    result = _cli(["replay", ulg, bad, "--config", config, "-o", folder, "--workers", 1,
                   "--report", "--json"])  # fmt: skip
    assert result.exit_code == 1
    # --json: a list of one object per log, as --help says
    printed = json.loads(result.stdout)
    assert isinstance(printed, list) and len(printed) == 2
    assert printed[0]["log"]["file"] == str(ulg) and printed[0]["events"]
    assert set(printed[1]) == {"log", "error"} and printed[1]["log"].endswith("broken.ulg")
    assert "a list of one object per log" in " ".join(_cli(["replay", "--help"]).output.split())
    assert sorted(p.name for p in folder.iterdir()) == [
        "events.csv",
        "report.html",
        "rotor-health.csv",
        "step.h5",
        "step.html",
    ]
    rows = _cells((folder / "report.html").read_text())
    assert rows[0][0] == "step" and rows[0][8] == "ok"
    assert rows[1][0].endswith("broken.ulg") and "not a readable ULog file" in rows[1][8]


@pytest.mark.parametrize(
    "args, message",
    [
        (["missing.h5"], "RESULTS: missing.h5: no such file"),
        (["{text}"], "not an HDF5 file"),
        (["{step}", "-o", "nofolder/x.html"], "folder nofolder does not exist"),
        (["{empty}"], "has no .h5 results files"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(runs, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("not results")
    (tmp_path / "empty").mkdir()
    names = {"text": "notes.txt", "step": runs["step"], "empty": "empty"}
    result = _cli(["report", *(a.format(**names) for a in args)])
    assert result.exit_code == 2
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "notes.txt"]


def test_replay_png_has_altitude_and_attitude_and_labels_clear_of_traces(runs, monkeypatch):
    """`quadcap plot` of a replay file: the altitude, climb-rate, attitude and yaw panels, and
    the events named in the legend, not written over the traces."""
    from quadcap import plotting

    figures = []
    monkeypatch.setattr(plotting, "save_figure", lambda fig, path, dpi: figures.append(fig))
    monkeypatch.setattr("matplotlib.pyplot.close", lambda fig=None: None)
    plotting.plot_replay(runs["step"], "unused.png", dpi=30)
    axes = figures[0].axes
    labels = [ax.get_ylabel() for ax in axes]
    for wanted in ("altitude $h$ (m)", "climb rate $v_h$ (m/s)", "attitude (deg)", "(deg)"):
        assert any(wanted in label for label in labels), (wanted, labels)
    assert all(not ax.texts for ax in axes)  # no annotation among the traces
    events = _summary(runs["step"])["events"]
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert [f"rotor {e['rotor']} at {e['onset']:.1f} s: {e['health']:.2f}" for e in events] == [
        t for t in legend if " at " in t
    ]


# ---------------------------------------------------------------- export


def test_export_csv_reads_back_as_the_results(runs, tmp_path):
    path = runs["step"]
    folder = tmp_path / "csv"
    result = _cli(["export", path, "--csv", folder])
    assert result.exit_code == 0, result.output
    series = folder / "step-series.csv"
    header = series.read_text().splitlines()[0].split(",")
    table = np.genfromtxt(series, delimiter=",", skip_header=1)  # empty cells: NaN
    with h5py.File(path) as f:
        np.testing.assert_allclose(table[:, 0], f["time"][()], atol=5e-7)
        m = f["estimate/k"].shape[1]
        for key in ("estimate/k", "smoothed/k", "smoothed/k_std", "assessment/P"):
            values = f[key][()].reshape(len(table), -1)
            names = [key.replace("/", ".")] if values.shape[1] == 1 else [
                f"{key.replace('/', '.')}_{i + 1}" for i in range(m)
            ]  # fmt: skip
            got = table[:, [header.index(n) for n in names]]
            np.testing.assert_array_equal(np.isnan(got), np.isnan(values))
            np.testing.assert_allclose(got, values, atol=5.1e-5, equal_nan=True)
        rho = f["assessment/rho_hat_exact"][()]
    got = table[:, header.index("assessment.rho_hat_exact")]
    np.testing.assert_allclose(got, rho, rtol=6e-6, atol=1e-12, equal_nan=True)
    rows = list(csv.DictReader((folder / "step-events.csv").open()))
    events = _summary(path)["events"]
    assert [(r["rotor"], float(r["onset_s"])) for r in rows] == [
        (str(e["rotor"]), round(e["onset"], 3)) for e in events
    ]
    again = _cli(["export", path, "--csv", folder])
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    assert _cli(["export", path, "--csv", series]).exit_code == 2  # a file, not a folder


# ---------------------------------------------------------------- in a real browser


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if path := shutil.which(name):
            return path
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright not installed (pip install .[test])"
    )
    binary = _chromium()
    if binary is None:
        pytest.skip("no Chromium binary found (apt-get install chromium; .ci/run installs it)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=binary, args=["--no-sandbox"])
        yield b
        b.close()


# Canvases in the page, Bokeh rendering them inside shadow roots.
_CANVASES = """() => { let n = 0; const walk = (root) => root.querySelectorAll('*').forEach(e => {
  if (e.tagName === 'CANVAS' && e.width > 0 && e.height > 0) n++;
  if (e.shadowRoot) walk(e.shadowRoot); }); walk(document); return n; }"""
# Bokeh's plot views once every one has drawn: each figure counted once.
_PLOTS = """() => { let n = 0; for (const v of Object.values(Bokeh.index)) {
  const walk = (w) => { if (w.model.type === 'Figure' || w.model.constructor.__name__ === 'Figure')
  n++; for (const c of (w.child_views || [])) walk(c); }; walk(v); } return n; }"""


def _open(browser, path: Path) -> tuple[object, list[str], list[str]]:
    """The page at 1366x768 once BokehJS has rendered (if it has plots): (page, console
    errors, requests that left file://)."""
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    errors: list[str] = []
    remote: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))

    def route(r):
        if r.request.url.startswith(("file:", "data:", "blob:")):
            r.continue_()
        else:
            remote.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.goto(path.as_uri())
    return page, errors, remote


def _rendered(page, figures: int) -> None:
    page.wait_for_function(
        "(n) => window.Bokeh && Bokeh.index && Object.keys(Bokeh.index).length > 0", arg=figures
    )
    page.wait_for_function(_CANVASES.replace("return n;", f"return n >= {figures};"))


def _not_blank(page, tmp_path: Path) -> None:
    """A screenshot of the first screen with marks of several colours on white."""
    import matplotlib.image

    shot = tmp_path / "shot.png"
    page.screenshot(path=str(shot))
    image = matplotlib.image.imread(shot)[..., :3]
    assert image.shape[:2] == (768, 1366)
    ink = np.any(image < 0.9, axis=2).mean()
    colours = len(np.unique((image * 15).round().reshape(-1, 3), axis=0))
    assert ink > 0.02 and colours > 20, (ink, colours)


def _readable(page) -> None:
    """No horizontal scrolling at 1366 px, the header text at a readable size."""
    width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= 1366, width
    size = page.evaluate("parseFloat(getComputedStyle(document.body).fontSize)")
    assert size >= 12


@pytest.mark.sampled(2)  # a browser each: the replay's and epsilon's pages by default
@pytest.mark.parametrize(
    "kind, figures",
    [("step", REPLAY_PANELS), ("simulation", SIMULATION_PANELS), ("epsilon", 1), ("fit", 1)],
)
def test_page_renders_in_chromium(browser, runs, tmp_path, kind, figures):
    html_path = runs[kind].with_suffix(".html")
    if not html_path.exists():
        assert _cli(["report", runs[kind], "-o", html_path]).exit_code == 0
    page, errors, remote = _open(browser, html_path)
    try:
        _rendered(page, figures)
        assert page.evaluate(_PLOTS) == figures
        assert page.evaluate(_CANVASES) >= figures
        _not_blank(page, tmp_path)
        _readable(page)
        if kind == "step":
            events = page.locator("table.sortable").first  # the events table, before the panels
            assert events.locator("tbody tr").count() == 1
    finally:
        page.close()
    assert errors == [] and remote == []


def test_fleet_page_in_chromium_sorts_and_links(browser, runs, tmp_path):
    out = tmp_path / "fleet.html"
    assert _cli(["report", runs["step"], runs["healthy"], "-o", out]).exit_code == 0
    page, errors, remote = _open(browser, out)
    try:
        names = page.locator("tbody tr td:first-child")
        assert names.all_inner_texts() == ["step", "healthy"]
        page.locator("th", has_text="events").click()  # ascending: the healthy log first
        assert names.all_inner_texts() == ["healthy", "step"]
        _readable(page)
        page.locator("a", has_text="step").click()
        page.wait_for_url("**/step.html")
        _rendered(page, REPLAY_PANELS)
        assert page.evaluate(_PLOTS) == REPLAY_PANELS
    finally:
        page.close()
    assert errors == [] and remote == []


@pytest.mark.shared_data(
    "px4-quadx-rotor-faults", "rflymad-hil-motor-failure/TestCase_1_2000000000.ulg"
)
@pytest.mark.parametrize(
    "log, config, panels, saturation",
    [
        (SHARED_LOG, "px4-quadx", REPLAY_PANELS, "PX4's multirotor_motor_limits"),
        # RflyMAD logs set-points and vehicle_status (offboard, armed) as well
        (RFLYMAD_LOG, "rflymad-hil", REPLAY_PANELS + MODE_PANEL, "PX4's multirotor_motor_limits"),
    ],
)
def test_real_log_page_shows_every_panel(browser, tmp_path, log, config, panels, saturation):
    out = tmp_path / "real.h5"
    result = _cli(["replay", log, "--config", config, "-o", out, "--report"])
    assert result.exit_code == 0, result.output
    page_path = out.with_suffix(".html")
    assert page_path.stat().st_size < 3e6  # the page's size target (3 MB)
    text = html.unescape(page_path.read_text())
    assert f"Saturation: {saturation}" in text
    assert ("offboard" in text) == (panels > REPLAY_PANELS)
    assert ("The log has no set-points" in text) == (config == "px4-quadx")
    # the header's times and the events' log clock are the CLI's (RflyMAD: from the log's start)
    s, header = _summary(out), _header_rows(page_path.read_text())
    landed = s["touchdown"]
    assert (landed is not None) == (config == "px4-quadx")  # RflyMAD's ends in free fall
    assert header["touch-down"] == (
        "none at the window's end" if landed is None else f"at {landed:.2f} s"
    )
    onsets = [f"{float(r['onset_s']):.2f}" for r in _events_csv(out)]
    column = 2 if config == "rflymad-hil" else 1
    assert [row[column] for row in _cells(page_path.read_text())] == onsets
    page, errors, remote = _open(browser, page_path)
    try:
        _rendered(page, panels)
        assert page.evaluate(_PLOTS) == panels
        _not_blank(page, tmp_path)
    finally:
        page.close()
    assert errors == [] and remote == []
