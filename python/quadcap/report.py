"""`quadcap report`: one self-contained HTML page per results file, in the manner of PX4's
Flight Review, and a fleet page for several.

Choices:
- Bokeh, Flight Review's own library: linked time axes, pan, zoom and hover read-outs in a
  static file. Only BokehJS's core bundle (about 1.3 MB) is inlined; the tables are plain HTML
  (sorted by a few lines of script), so the page opens offline and needs no widget bundle.
- Long files are decimated per trace through the envelope of `formats.simulation`
  (`envelope_rows`, SPANS spans): each span keeps its extremes, so each pixel column spans
  what every row would have drawn; values travel as float32.
- A replay page's panels show time from the log's start (t = 0 at the ULog's first timestamp,
  as Flight Review does; the log clock where the log has none). Every other output (the CLI
  summary and its JSON, the events CSV, `quadcap plot`) is on the log clock (s since boot),
  so the header names the page's clock once, and every time in the header and the events
  table gives the log clock beside it ("19.13 s (log clock 58.04 s)"), as the hover read-out
  does; angles in degrees. The header and the events table say what the CLI summary says:
  rho_hat's least, R where it came from the log, each event's detected time (the smoothed
  one is no on-board reaction time: the page says why) and the height it lost, with where
  that bottomed out from replay.HEIGHT_SHOWN on. The health bands are the events' intervals'
  (k_hat +- z sigma, z the event rule's, sigma with the log's healthy scatter:
  diagnosis.fault_events).
  Set-points, flight modes and arming come from the results file where the log had them
  (`setpoint/x`, `status/`); a panel the log cannot fill says so in a note. Saturation is
  PX4's own (`multirotor_motor_limits`: valid, and a motor at its upper or lower limit) where
  logged, else read off the logged commands: at or beyond the config's PWM or normalised
  limits.
- Several results: the fleet page at the output, and each file's page beside it as
  <results stem>.html; all of them appear together (formats.hdf5.together).
- Colours: the Okabe-Ito colour-blind-safe palette (Bokeh's Colorblind8).
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadcap import interrupt
from quadcap.airframe import STATE_UNITS, STATES
from quadcap.config import EVENTS, EventRule
from quadcap.diagnosis import WHOLE_FLIGHT, healthy_scatter
from quadcap.formats import epsilon as epsilon_format
from quadcap.formats import fit as fit_format
from quadcap.formats import hdf5
from quadcap.formats import replay as replay_format
from quadcap.formats import simulation as sim
from quadcap.replay import HEIGHT_SHOWN, intervals, shortfall_lines, worth_showing
from quadcap.schema import ConfigError, reads

KINDS = (sim.KIND, replay_format.KIND, epsilon_format.KIND, fit_format.KIND)
SPANS = 1000  # envelope spans per trace: about the pixel columns of a panel at 1366 px
PANEL_HEIGHT = 210  # px
# Okabe-Ito (bokeh.palettes.Colorblind8) in the order blue, orange, green, vermillion, ...
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#56B4E9", "#CC79A7", "#F0E442", "#000000")
GREY = "#777777"
FLEET_PAGE = "report.html"


# ---------------------------------------------------------------- paths and the entry


def default_output(results: Sequence[str | Path]) -> Path:
    """RESULTS with the suffix .html for one file, report.html in the working directory for
    several."""
    files = expand_results(results)
    return files[0].with_suffix(".html") if len(files) == 1 else Path.cwd() / FLEET_PAGE


def beside(results: Sequence[Path], table: Path) -> Path:
    """The report written beside a replay's results: <stem>.html beside one results file; for
    several, the fleet page beside the events table (each log's page beside its file)."""
    return results[0].with_suffix(".html") if len(results) == 1 else table.with_name(FLEET_PAGE)


def expand_results(results: Sequence[str | Path]) -> list[Path]:
    """Results files, a folder standing for its *.h5 files (sorted)."""
    files: list[Path] = []
    for item in results:
        path = Path(item)
        if path.is_dir():
            found = sorted(path.glob("*.h5"))
            if not found:
                raise ConfigError(f"RESULTS: folder {path} has no .h5 results files")
            files += found
        else:
            files.append(path)
    for path in files:
        reads(path)
    return files


def page_paths(files: Sequence[Path], output: Path) -> list[Path]:
    """The page of each results file: `output` for one, <stem>.html beside `output` for
    several (then `output` is the fleet page)."""
    if len(files) == 1:
        return [output]
    pages = [output.with_name(f"{f.stem}.html") for f in files]
    for page, f in zip(pages, files, strict=True):
        if page == output:
            raise ConfigError(f"output: {output} is also the page of {f}")
        if pages.count(page) > 1:
            raise ConfigError(f"RESULTS: two results files named {f.stem!r} share one page")
    return pages


def check_outputs(files: Sequence[Path], output: Path, force: bool) -> list[Path]:
    """Every page the report writes, checked before any work (hdf5.check_output)."""
    pages = page_paths(files, output)
    extra = [output] if len(files) > 1 else []
    for path in (*pages, *extra):
        hdf5.check_output(path, "output", force)
    return pages


def write_report(
    files: Sequence[Path],
    output: Path,
    failed: Sequence[tuple[str, str]] = (),
    workers: int | None = None,
) -> list[Path]:
    """One page per results file and, for several (or with `failed` logs: (log, error) rows
    of a replay), the fleet page at `output`; all written together. Several pages are built on
    `workers` processes (default: every core). Returns the paths written."""
    pages = page_paths(files, output) if len(files) > 1 or not failed else []
    if failed and len(files) == 1:
        pages = [output.with_name(f"{files[0].stem}.html")]
    written: list[Path] = []
    with hdf5.together():
        for page, text in zip(pages, _pages_html(files, workers), strict=True):
            _write(page, text)
            written.append(page)
        if len(files) > 1 or failed:
            rows = [fleet_row(f, page.name) for f, page in zip(files, pages, strict=True)]
            rows += [{"log": log, "status": "error", "error": err} for log, err in failed]
            _write(output, fleet_html(rows))
            written.insert(0, output)
    return written


def _pages_html(files: Sequence[Path], workers: int | None) -> Iterator[str]:
    """The page of each file, in order: in this process for one, else on a process pool (Bokeh
    spends about 0.5 s building a page's models, in Python)."""
    count = min(len(files), workers or os.cpu_count() or 1)
    if count <= 1:
        yield from (page_html(f) for f in files)
        return
    pool = ProcessPoolExecutor(count, initializer=interrupt.worker)
    try:
        yield from pool.map(page_html, files)
    finally:  # interrupted or failed: the pages not yet built are not waited for
        pool.shutdown(wait=True, cancel_futures=True)


def _write(path: Path, text: str) -> None:
    with hdf5.atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def results_kind(path: Path) -> str:
    with hdf5.open_results(path, KINDS, "RESULTS") as f:
        return hdf5.text_attr(f, hdf5.KIND)


def page_html(path: Path) -> str:
    """The page of one results file, by its kind."""
    kind = results_kind(path)
    build = {
        replay_format.KIND: _replay_page,
        sim.KIND: _simulation_page,
        epsilon_format.KIND: _epsilon_page,
        fit_format.KIND: _fit_page,
    }[kind]
    return build(path)


# ---------------------------------------------------------------- HTML around the plots

_CSS = """
body{font-family:system-ui,sans-serif;margin:12px 18px;color:#222;max-width:1600px}
h1{font-size:1.35em;margin:.2em 0} h2{font-size:1.1em;margin:1em 0 .3em}
table{border-collapse:collapse;font-size:.9em;margin:.3em 0}
td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}
th{background:#f2f2f2} th.sort{cursor:pointer} .num{text-align:right}
.note{color:#555;font-size:.85em;margin:.2em 0} .error{color:#b00}
dl.header{display:grid;grid-template-columns:max-content auto;gap:1px 14px;margin:.3em 0}
dl.header dt{font-weight:600} dl.header dd{margin:0}
"""
# Clicking a header sorts its table by that column (numbers as numbers), again to reverse.
_SORT_JS = """
document.querySelectorAll('table.sortable').forEach(function(t){
 t.querySelectorAll('th').forEach(function(th,i){th.classList.add('sort');
  th.addEventListener('click',function(){var b=t.tBodies[0],r=[].slice.call(b.rows),
   up=th.dataset.up!=='1';th.dataset.up=up?'1':'0';
   function v(x){var c=x.cells[i],s=c.dataset.v!==undefined?c.dataset.v:c.textContent,
    n=parseFloat(s);return isNaN(n)?s:n;}
   r.sort(function(a,b2){var x=v(a),y=v(b2);if(typeof x!==typeof y){x=String(x);y=String(y);}
    return (x<y?-1:x>y?1:0)*(up?1:-1);});r.forEach(function(x){b.appendChild(x);});});});});
"""

_bokeh_js: str | None = None


def _bokeh_resources() -> str:
    """BokehJS's core bundle inlined (read once per process)."""
    global _bokeh_js
    if _bokeh_js is None:
        from bokeh.resources import Resources

        _bokeh_js = Resources(mode="inline", components=["bokeh"]).render_js()
    return _bokeh_js


def _document(title: str, body: str, plots: Any = None, after: str = "") -> str:
    """A complete page: `body` (HTML), the Bokeh layout `plots`, then `after` (HTML),
    everything inlined."""
    script = div = resources = ""
    if plots is not None:
        from bokeh.embed import components

        script, div = components(plots)
        resources = _bokeh_resources()
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style>{resources}</head>"
        f"<body>{body}{div}{after}<script>{_SORT_JS}</script>{script}</body></html>\n"
    )


def _table(
    header: Sequence[str | tuple[str, str]], rows: Sequence[Sequence[Any]], css: str = ""
) -> str:
    """An HTML table; a header is text, or (text, tooltip); a cell is text, or (text, sort
    value), or ("<a ...>", value, True)."""

    def cell(c: Any) -> str:
        if isinstance(c, tuple):
            text = c[0] if len(c) > 2 and c[2] else html.escape(str(c[0]))
            return f"<td data-v='{html.escape(str(c[1]))}'>{text}</td>"
        return f"<td>{html.escape(str(c))}</td>"

    def head_cell(h: str | tuple[str, str]) -> str:
        if isinstance(h, tuple):
            return f"<th title='{html.escape(h[1])}'>{html.escape(h[0])}</th>"
        return f"<th>{html.escape(h)}</th>"

    head = "".join(head_cell(h) for h in header)
    body = "".join("<tr>" + "".join(cell(c) for c in r) + "</tr>" for r in rows)
    return f"<table class='{css}'><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _header(items: Sequence[tuple[str, str]]) -> str:
    cells = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in items)
    return f"<dl class='header'>{cells}</dl>"


def _num(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _is_time(key: str) -> bool:
    """A summary key whose value is a time in s (a simulation's: fault_onset, crash_time, ...)."""
    return key in ("duration", "fault_onset") or key.endswith("_time")


def _summary_table(summary: dict[str, Any]) -> str:
    """The scalar entries of a summary: times to the ms as the CLI summary prints them, other
    numbers to 4 significant digits."""
    rows = []
    for key, value in summary.items():
        if isinstance(value, (dict, list)):
            continue
        digits = ".3f" if _is_time(key) else ".4g"
        text = (
            f"{value:{digits}}" if isinstance(value, float) else "" if value is None else str(value)
        )
        rows.append((key, text))
    return _table(("summary", "value"), rows)


# ---------------------------------------------------------------- plots


@dataclass
class _Axes:
    """The shared time axis of a page's panels and the hover read-out of time."""

    x_range: Any
    offset: float  # s added to the page's time for the log clock (hover)
    label: str


def _panel(axes: _Axes, ylabel: str, height: int = PANEL_HEIGHT, **kwargs: Any) -> Any:
    from bokeh.plotting import figure

    p = figure(
        height=height,
        sizing_mode="stretch_width",
        x_range=axes.x_range,
        tools="xpan,xwheel_zoom,box_zoom,reset,save",
        active_scroll="xwheel_zoom",
        active_drag="xpan",
        x_axis_label=axes.label,
        y_axis_label=ylabel,
        output_backend="canvas",
        **kwargs,
    )
    p.toolbar.logo = None
    return p


def _hover(p: Any, axes: _Axes, renderers: list[Any], fields: Sequence[tuple[str, str]]) -> None:
    """A read-out of time, log clock and `fields` ((label, "@column{format} unit")) on the
    given line renderers."""
    from bokeh.models import CustomJSHover, HoverTool

    clock = CustomJSHover(
        args={"offset": axes.offset},
        code="return format === 'clock' ? (value + offset).toFixed(3) : value.toFixed(3);",
    )
    tips = [("t", "@t{0.000} s"), ("log clock", "@t{clock} s"), *fields]
    p.add_tools(
        HoverTool(renderers=renderers, tooltips=tips, formatters={"@t": clock}, mode="vline")
    )


def _source(t: np.ndarray, **columns: np.ndarray) -> Any:
    """A data source of one trace (or band), decimated to its envelope, as float32."""
    from bokeh.models import ColumnDataSource

    values = np.column_stack(list(columns.values()))
    rows = sim.envelope_rows(values, SPANS)
    with np.errstate(over="ignore"):  # beyond float32 (only a damaged file): shown as inf
        data = {"t": np.asarray(t[rows], np.float32)}
        data.update({k: np.asarray(v[rows], np.float32) for k, v in columns.items()})
    return ColumnDataSource(data=data)


def _legend_outside(p: Any) -> None:
    """The legend right of the panel, clear of the traces; a click hides a trace."""
    if p.legend:
        legend = p.legend[0]
        legend.click_policy = "hide"
        legend.label_text_font_size = "8pt"
        legend.spacing = 0
        p.add_layout(legend, "right")


def _shade(p: Any, spans: Sequence[Sequence[float]], color: str, alpha: float) -> None:
    """Vertical bands over [start, end] (a `quad` per band, over the whole height)."""
    from bokeh.models import BoxAnnotation

    for lo, hi in spans:
        p.add_layout(
            BoxAnnotation(left=lo, right=hi, fill_color=color, fill_alpha=alpha, line_alpha=0)
        )


def _merged(spans: Sequence[Sequence[float]], gap: float) -> list[list[float]]:
    """Intervals closer than `gap` merged (hundreds of bands of a pixel each cost, show
    nothing)."""
    out: list[list[float]] = []
    for lo, hi in sorted((float(a), float(b)) for a, b, *_ in spans):
        if out and lo - out[-1][1] <= gap:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return out


def _layout(panels: list[Any]) -> Any:
    from bokeh.layouts import gridplot

    for p in panels:
        _legend_outside(p)
        for r in p.renderers:
            # no selection and legend clicks hide (not mute): the glyph API's two extra glyphs
            # a renderer (a third of a page's models) are left to BokehJS's defaults
            if hasattr(r, "nonselection_glyph"):
                r.nonselection_glyph = "auto"
                r.muted_glyph = "auto"
    for p in panels[:-1]:  # one time-axis label, under the last panel (the axes are linked)
        p.xaxis.axis_label = None
    return gridplot(
        [[p] for p in panels],
        sizing_mode="stretch_width",
        merge_tools=True,
        toolbar_location="right",
    )


# ---------------------------------------------------------------- the replay page

DEG = 180.0 / math.pi
# PX4's vehicle_status.nav_state and arming_state values (uORB VehicleStatus)
NAV_STATES = {
    0: "manual",
    1: "altitude",
    2: "position",
    3: "mission",
    4: "hold",
    5: "return",
    10: "acro",
    12: "descend",
    13: "termination",
    14: "offboard",
    15: "stabilized",
    17: "takeoff",
    18: "land",
    19: "follow target",
    20: "precision land",
    21: "orbit",
    22: "VTOL takeoff",
}
ARMED = 2
# multirotor_motor_limits.saturation_status: bit 0 valid, bits 1-2 a motor at its upper / lower
# limit (the further bits say which axis the allocation gave up)
SATURATION_VALID, SATURATION_MOTOR = 0b1, 0b110


def _logged_saturation(status: np.ndarray) -> np.ndarray | None:
    """Rows where PX4 reported a motor at a limit, or None when the log has no such report."""
    known = np.isfinite(status)
    if not known.any():
        return None
    bits = np.where(known, status, 0).astype(np.int64)
    return ((bits & SATURATION_VALID) != 0) & ((bits & SATURATION_MOTOR) != 0)


def _runs_of(t: np.ndarray, values: np.ndarray) -> list[tuple[float, float, float]]:
    """(start, end, value) of each run of equal finite values."""
    out: list[tuple[float, float, float]] = []
    known = np.flatnonzero(np.isfinite(values))
    if not known.size:
        return out
    v = values[known]
    cuts = np.flatnonzero(np.diff(v) != 0) + 1
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(v)], strict=True):
        out.append((float(t[known[a]]), float(t[known[b - 1]]), float(v[a])))
    return out


@dataclass(frozen=True)
class _Clock:
    """A replay page's time: the log clock (s since boot) less `offset`, the log clock at the
    log's start (0: the page is on the log clock)."""

    offset: float
    axis: str  # the panels' time-axis label
    what: str  # the header's line on the clock

    def at(self, t: float, digits: int = 2) -> str:
        """A log-clock time as the page shows it, the log clock beside it where they differ."""
        page = f"{t - self.offset:.{digits}f} s"
        return page if self.offset == 0 else f"{page} (log clock {t:.{digits}f} s)"

    def span(self, lo: float, hi: float, digits: int = 2) -> str:
        page = f"{lo - self.offset:.{digits}f}-{hi - self.offset:.{digits}f} s"
        if self.offset == 0:
            return page
        return f"{page} (log clock {lo:.{digits}f}-{hi:.{digits}f} s)"


# Where the log-clock times of the other outputs are.
_OTHERS = "the CLI summary and its JSON, the events CSV and quadcap plot"


def _clock(r: sim.Results) -> _Clock:
    """The page's clock: from the log's start (the ULog's first timestamp), else the log's."""
    start_us = r.attrs.get(replay_format.IDENTITY_PREFIX + "start_timestamp_us")
    if not isinstance(start_us, (int, np.integer)) or isinstance(start_us, bool):
        return _Clock(
            0.0,
            "t (s of the log clock)",
            f"s of the log clock (since boot; the log has no start timestamp), as {_OTHERS} "
            "show them",
        )
    offset = float(start_us) / 1e6
    if offset == 0:
        return _Clock(0.0, "t (s of the log clock)", f"s of the log clock, as {_OTHERS} show them")
    return _Clock(
        offset,
        "t (s from the log's start)",
        f"s from the log's start (its first timestamp, log clock {offset:.2f} s), as Flight "
        f"Review shows them; in parentheses the log clock (s since boot) that {_OTHERS} use",
    )


def _replay_header(r: sim.Results, path: Path, clock: _Clock) -> list[tuple[str, str]]:
    s, attrs = r.summary, r.attrs
    log = s.get("log", {})
    name = log.get("log_name") or Path(str(log.get("file", path))).name
    vehicle = " ".join(x for x in (log.get("sys_name") or "", s.get("airframe", "")) if x)
    version = log.get("ver_sw_release") or log.get("ver_sw") or "not logged"
    window = s.get("window") or [float(r.time[0]), float(r.time[-1])]
    scale = s.get("thrust_scale") or {}
    scale_text = "none"
    if scale.get("scale") is not None:
        hover = scale.get("window")
        source = scale.get("source", "")
        scale_text = (
            f"{scale['scale']:.3f}, {source} {clock.span(hover[0], hover[1], 1)}"
            if hover
            else f"{scale['scale']:.3f} ({source})"
        )
    lost, rho = s.get("control_lost"), s.get("rho_hat_exact_min")  # the reader requires both
    rows = [
        ("log", str(name)),
        ("file", str(log.get("file", ""))),
        ("vehicle", vehicle or "not logged"),
        ("PX4 version", str(version)),
        ("date", str(log.get("start_time") or "not logged")),
        ("times on this page", clock.what),
        (
            "flight window",
            f"{clock.span(window[0], window[1])}, {window[1] - window[0]:.1f} s "
            f"({s.get('window_source', '')})",
        ),
        ("estimate shown", _shown_text(s)),
        ("thrust scale", scale_text),
        ("P against", str(s.get("reference", ""))),
    ]
    noise = s.get("measurement_noise") or {}
    if noise.get("source") == "log":  # as replay.format_summary prints it
        sd = ", ".join(f"{v:.2g}" for v in np.sqrt(noise["R"]))
        rows.append(("measurement noise (sd)", f"from the log: {sd}"))
    rows += [
        ("control lost", f"at {clock.at(lost['time'])}, {lost['reason']}" if lost else "no"),
    ]
    if "touchdown" in s:  # files before it have none
        landed = s["touchdown"]
        landing = f"at {clock.at(landed)}" if landed is not None else "none at the window's end"
        rows.append(("touch-down", landing))
    rows += [
        ("capability P min", _capability_text(s, clock)),
        ("rho_hat (exact) min", "n/a" if rho is None else f"{rho:.4f}"),
        ("hover infeasible", _infeasible_text(s, clock)),
        ("created", f"{attrs.get('created', '')}, quadcap {attrs.get('quadcap_version', '')}"),
    ]
    return rows


def _capability_text(summary: dict[str, Any], clock: _Clock) -> str:
    """The least P, when, and why (replay.shortfall_lines; older files: no why)."""
    p_min, at = summary.get("capability_min"), summary.get("capability_min_time")
    if p_min is None:
        return "n/a (nothing assessable)"
    text = _num(p_min) + (f" at {clock.at(at)}" if at is not None else "")
    short = summary.get("capability_shortfall")
    return text if short is None else f"{text}: " + "; ".join(shortfall_lines(short))


def _infeasible_text(summary: dict[str, Any], clock: _Clock) -> str:
    """The time hover was infeasible, as the CLI summary says it (replay.format_summary)."""
    spans = summary.get("hover_infeasible", [])
    total = sum(b - a for a, b, *_ in spans)
    if not spans:
        return "no"
    if len(spans) == 1:
        return f"{total:.2f} s, at {clock.at(spans[0][0])}"
    return f"{total:.2f} s in {len(spans)} intervals, the first at {clock.at(spans[0][0])}"


def _shown_text(summary: dict[str, Any]) -> str:
    shown = summary.get("estimate", "causal")
    other = "causal" if shown == "smoothed" else "smoothed"
    return f"{shown} (solid; {other} dashed)"


def _detected_note(summary: dict[str, Any]) -> str:
    """What an event's `detected` time is, for the estimate the events come from."""
    if summary.get("estimate") == "smoothed":
        return (
            "detected: when the smoothed estimate's evidence crossed the event rule's threshold. "
            "The smoothed estimate has seen the whole log, so this is not an on-board reaction "
            "time (a causal replay's detected time is)."
        )
    return (
        "detected: when the causal estimate's evidence crossed the event rule's threshold, "
        "as a detector running on board with this estimate would have raised the event."
    )


def _bottom_text(event: dict[str, Any], clock: _Clock) -> str:
    """Where a height loss of at least replay.HEIGHT_SHOWN bottomed out, as the CLI summary
    says it; blank below that, or in files before height_lost."""
    if event.get("height_lost", 0.0) < HEIGHT_SHOWN:
        return ""
    low = event["lowest"]
    return (
        f"to {low['h']:.1f} m at {clock.at(low['time'])}, sinking at up to "
        f"{event['sink_rate']:.1f} m/s"
    )


def _events_table(summary: dict[str, Any], clock: _Clock) -> str:
    """The events, times on the page's clock; where that is not the log clock, the log clock's
    (the events CSV's onset_s and end_s) in columns of their own. The height lost while each
    was active, and where it bottomed out where that is at least replay.HEIGHT_SHOWN (blank
    in files before height_lost)."""
    events = summary.get("events", [])
    if not events:
        return "<p>No fault events.</p>"
    both = clock.offset != 0
    rows = []
    for e in events:
        times = []
        for t in (e["onset"], e.get("detected"), e.get("end")):
            if t is None:
                times.append([("", ""), ("", "")])
            else:
                times.append([(f"{t - clock.offset:.2f}", t), (f"{t:.2f}", t)])
        onset, detected, end = times
        lost = e.get("height_lost")
        rows.append(
            (
                e["rotor"],
                *(onset if both else onset[:1]),
                *(detected if both else detected[:1]),
                *(end if both else end[:1]),
                f"{e['health']:.2f} [{e['health_low']:.2f}, {e['health_high']:.2f}]",
                e.get("ended", ""),
                ("" if lost is None else f"{lost:.1f}", "" if lost is None else lost),
                _bottom_text(e, clock),
            )
        )
    note = _detected_note(summary)
    names: list[tuple[str, str | None]] = [("onset", None), ("detected", note), ("end", None)]
    times_header: list[str | tuple[str, str]] = []
    for name, tip in names:
        columns = [f"{name} (s)", f"{name}, log clock (s)"] if both else [f"{name} (s)"]
        times_header += [c if tip is None else (c, tip) for c in columns]
    header = (
        "rotor",
        *times_header,
        "health [interval]",
        "ended",
        "height lost (m)",
        f"bottomed out (loss of {HEIGHT_SHOWN:g} m or more)",
    )
    return _table(header, rows, "sortable") + f"<p class='note'>{html.escape(note)}</p>"


def _outputs_table(summary: dict[str, Any], clock: _Clock) -> str:
    """Outputs that left the mixer, health events they explain, and the autopilot's own fault
    and mode messages, in time order on the page's clock (docs/method.md §9.12), as the CLI
    summary lists them; nothing where there are none (a PX4 log, a file before them)."""
    rows = [
        ((f"{e['onset'] - clock.offset:.2f}", e["onset"]), "quadcap", e["text"])
        for e in summary.get("output_events", [])
    ]
    rows += [
        (
            (f"{e['onset'] - clock.offset:.2f}", e["onset"]),
            "quadcap",
            f"rotor {e['rotor']} health {e['health']:.2f}, explained by the output of rotor "
            + " and ".join(map(str, e["explained_by_outputs"]))
            + " leaving the mixer",
        )
        for e in summary.get("explained_events", [])
    ]
    rows += [
        ((f"{m['time'] - clock.offset:.2f}", m["time"]), f"autopilot ({m['source']})", m["text"])
        for m in summary.get("autopilot_messages", [])
        if worth_showing(m)
    ]
    if not rows:
        return ""
    rows.sort(key=lambda r: r[0][1])
    return "<h3>Outputs and the autopilot's messages</h3>" + _table(
        ("time (s)", "from", "what (its own times on the log clock)"), rows, "sortable"
    )


def _rotor_health_table(summary: dict[str, Any]) -> str:
    """Each rotor's health over the steady flight with its interval, as the CLI summary gives
    it (docs/method.md §9.10); nothing for a file written before it."""
    health = summary.get("rotor_health")
    if not health:
        return ""
    lost = {e["rotor"] for e in summary.get("events", []) if e.get("kind") == WHOLE_FLIGHT}
    rows = []
    for h in health:
        value = h["health"]
        span = "" if h["low"] is None else f"[{h['low']:.2f}, {h['high']:.2f}]"
        rows.append(
            (
                h["rotor"],
                ("" if value is None else f"{value:.3f}", "" if value is None else value),
                span,
                "" if h["sigma"] is None else f"{h['sigma']:.4f}",
                f"-{h['allowance'][0]:.3f} / +{h['allowance'][1]:.3f}",
                "yes" if h["rotor"] in lost else "no",
            )
        )
    first, ref = health[0], summary.get("rotor_health_reference")
    note = (
        f"Over {first['steady_s']:.1f} s of steady flight in {first['blocks']} blocks. "
        + (
            f"Relative to the healthy flight {ref}; the CG allowance is what the CG moving "
            f"{100 * first['cg_offset']:g} % of the rotor distance between flights can do."
            if ref
            else f"The CG allowance is what a CG {100 * first['cg_offset']:g} % of the rotor "
            "distance off the middle can make a healthy rotor read (the model puts it at the "
            "centre); a replay relative to a healthy flight of the vehicle removes it."
        )
        + " A whole-flight loss: the interval (health -+ z sigma, widened by the allowance) "
        "lies below 1."
    )
    header = (
        "rotor",
        "health",
        "interval",
        ("sigma", "standard deviation of the mean of the steady blocks"),
        ("CG allowance", "how far below / above 1 the CG alone can make a healthy rotor read"),
        "whole-flight loss",
    )
    return (
        "<h2>Rotor health over the steady flight</h2>"
        + _table(header, rows, "sortable")
        + f"<p class='note'>{html.escape(note)}</p>"
    )


def _event_z(r: sim.Results) -> tuple[float, str]:
    """The event rule's z (log.events.z of the file's config: what the events' intervals used)
    and where it came from."""
    try:
        data = yaml.safe_load(str(r.attrs.get("config", ""))) or {}
        events = (data.get("log") or {}).get("events")
        return float(EVENTS.read(events, "log.events")["z"]), "log.events.z"
    except (yaml.YAMLError, ConfigError, AttributeError):
        return EventRule.z, "the default log.events.z: the file's config is unreadable"


def health_band(k: np.ndarray, k_std: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The health band k_hat -+ z sigma, clipped to [0, 1], with sigma^2 = k_std^2 + s^2, s
    the log's healthy scatter over the rows k_hat has (outside them it is NaN): the sigma of
    the fault events' intervals (diagnosis.fault_events, whose interval is the event's median
    k_hat -+ z times its median sigma). NaN k_std: no band. Returns (low, high, s)."""
    scatter = healthy_scatter(k, np.ones(len(k), dtype=bool))
    half = z * np.sqrt(k_std**2 + scatter**2)
    return np.clip(k - half, 0, 1), np.clip(k + half, 0, 1), scatter


def _saturation(logged: np.ndarray, summary: dict[str, Any], pwm: bool) -> np.ndarray:
    """Rows x rotors: the logged command at or beyond its limits (PWM from the config, or 0
    and 1 normalised); within 0.5 % of the range."""
    thrust = summary.get("thrust") or {}
    lo = np.asarray(thrust.get("pwm_min") or [1000.0], float) if pwm else np.zeros(1)
    hi = np.asarray(thrust.get("pwm_max") or [2000.0], float) if pwm else np.ones(1)
    tol = 0.005 * (hi - lo)
    with np.errstate(invalid="ignore"):
        return (logged >= hi - tol) | (logged <= lo + tol)


def _mode_panel(axes: _Axes, t: np.ndarray, a: dict[str, np.ndarray]) -> Any:
    """Flight-mode bands (one colour a mode, its name on hover) over armed shading, from
    vehicle_status; None when the log has none."""
    from bokeh.models import ColumnDataSource, HoverTool

    nav = a.get(replay_format.STATUS_NAV, np.full(len(t), np.nan))
    arming = a.get(replay_format.STATUS_ARMING, np.full(len(t), np.nan))
    modes = _runs_of(t, nav)
    if not modes:
        return None
    p = _panel(axes, "flight mode", height=110, y_range=(0, 1))
    p.yaxis.visible = False
    armed = [[lo, hi] for lo, hi, v in _runs_of(t, arming) if v == ARMED]
    _shade(p, armed, GREY, 0.15)
    codes = sorted({v for *_, v in modes})
    names = [NAV_STATES.get(int(v), f"nav_state {int(v)}") for *_, v in modes]
    data = {
        "left": [lo for lo, *_ in modes],
        "right": [hi for _, hi, _ in modes],
        "mode": names,
        "color": [PALETTE[codes.index(v) % len(PALETTE)] for *_, v in modes],
    }
    bars = p.quad(
        left="left",
        right="right",
        bottom=0.25,
        top=0.75,
        color="color",
        alpha=0.6,
        source=ColumnDataSource(data=data),
    )
    p.add_tools(HoverTool(renderers=[bars], tooltips=[("mode", "@mode")]))
    p.title.text = "flight mode (vehicle_status.nav_state; grey: armed)"
    return p


def _replay_page(path: Path) -> str:
    from bokeh.models import Range1d, Span

    r = replay_format.read(path)
    a, s = r.arrays, r.summary
    clock = _clock(r)
    clock0 = clock.offset
    t = r.time - clock0
    axes = _Axes(Range1d(float(t[0]), float(t[-1])), clock0, clock.axis)
    smoothed = replay_format.SMOOTHED_K in a
    shown = "smoothed" if smoothed and s.get("estimate") == "smoothed" else "causal"
    m = a[replay_format.ESTIMATE_K].shape[1]
    duration = float(t[-1] - t[0])
    shift = [[lo - clock0, hi - clock0] for lo, hi, *_ in s.get("hover_infeasible", [])]
    infeasible = _merged(shift, duration / 2000)
    outside = [[lo - clock0, hi - clock0] for lo, hi, *_ in s.get("outside_hover_model", [])]
    notes = []

    # rotor health, smoothed and causal, the shown one with the events' band; events shaded
    z, z_source = _event_z(r)
    ph = _panel(axes, "rotor health k̂ (1 = healthy)", height=260, y_range=(-0.05, 1.1))
    _shade(ph, outside, GREY, 0.12)
    lines = []
    estimates = [("causal", replay_format.ESTIMATE_K, replay_format.ESTIMATE_K_STD)]
    if smoothed:
        estimates.append(("smoothed", replay_format.SMOOTHED_K, replay_format.SMOOTHED_K_STD))
    scatter = math.nan
    for name, key_k, key_std in estimates:
        main = name == shown
        k_all = a[key_k]
        lo, hi, s_k = health_band(k_all, a.get(key_std, np.full_like(k_all, np.nan)), z)
        scatter = s_k if main else scatter
        for i in range(m):
            c = PALETTE[i % len(PALETTE)]
            src = _source(t, k=k_all[:, i], lo=lo[:, i], hi=hi[:, i])
            label = f"rotor {i + 1}" if main else f"rotor {i + 1} {name}"
            if main:
                ph.varea(
                    "t",
                    "lo",
                    "hi",
                    source=src,
                    fill_color=c,
                    fill_alpha=0.08,
                    legend_label=label,  # one entry, and one click, for the line and its band
                )
                lines.append(
                    ph.line("t", "k", source=src, color=c, line_width=1.6, legend_label=label)
                )
            else:
                ph.line(
                    "t",
                    "k",
                    source=src,
                    color=c,
                    line_width=0.8,
                    line_dash="dashed",
                    alpha=0.8,
                    legend_label=f"{name} (dashed)",
                )
        if not main:  # drawn last in the legend entry, over the rotors' colours: a neutral key
            ph.line([], [], color=GREY, line_dash="dashed", legend_label=f"{name} (dashed)")
    for e in s.get("events", []):
        c = PALETTE[(e["rotor"] - 1) % len(PALETTE)]
        end = e["end"] if e["end"] is not None else r.time[-1]
        _shade(ph, [[e["onset"] - clock0, end - clock0]], c, 0.18)
    _hover(ph, axes, lines, [("k̂", "@k{0.000}"), ("band", "@lo{0.00} - @hi{0.00}")])
    ph.title.text = (
        f"rotor health ({shown} thick, ±{z:g}σ band as in the events' intervals; shaded: fault "
        "events, grey: outside the hover model)"
    )
    notes.append(
        f"Health band: k̂ ± {z:g}σ ({z_source}), σ² = k_std² + s², s = {scatter:.2g} the log's "
        "healthy scatter: the σ of the events' intervals, which are an event's median k̂ ± "
        f"{z:g} times its median σ."
    )

    # capability P and rho_hat, hover infeasible shaded
    key_p = replay_format.SMOOTHED_P if shown == "smoothed" else replay_format.P
    key_rho = replay_format.SMOOTHED_RHO_EXACT if shown == "smoothed" else replay_format.RHO_EXACT
    key_fit = replay_format.SMOOTHED_RHO_FIT if shown == "smoothed" else replay_format.RHO_FIT
    pp = _panel(axes, "capability P (1)", y_range=(-0.05, 1.05))
    _shade(pp, infeasible, PALETTE[3], 0.25)
    src = _source(t, P=a[key_p])
    lp = pp.line("t", "P", source=src, color=PALETTE[3], line_width=1.4, legend_label="P")
    _hover(pp, axes, [lp], [("P", "@P{0.000}")])
    pp.title.text = "capability P (red bands: hover infeasible)"
    unit = r.units.get(replay_format.RHO_EXACT, "")
    pr = _panel(axes, f"ρ̂ ({unit.split(' (')[0]})")
    _shade(pr, infeasible, PALETTE[3], 0.25)
    pr.add_layout(Span(location=0, dimension="width", line_color=GREY, line_width=1))
    src = _source(t, rho=a[key_rho])
    lr = pr.line("t", "rho", source=src, color=PALETTE[2], line_width=1.4, legend_label="ρ̂ exact")
    src_fit = _source(t, rho=a[key_fit])
    fam = r.assessment.get("fit_family", "")
    pr.line(
        "t",
        "rho",
        source=src_fit,
        color=PALETTE[5],
        line_width=1.0,
        line_dash="dashed",
        legend_label=f"ρ̂ fit ({fam})",
    )
    _hover(pr, axes, [lr], [("ρ̂ exact", "@rho{0.0000}")])
    pr.title.text = f"recovery margin ρ̂, {unit} (below 0: hover infeasible)"

    # motor commands and saturation
    logged = a.get(replay_format.COMMAND_LOGGED, a[replay_format.COMMAND_F])
    cmd_units = r.units.get(replay_format.COMMAND_LOGGED, "N")
    pwm = "PWM" in cmd_units
    pc = _panel(axes, f"motor command ({cmd_units})")
    reported = _logged_saturation(a.get(replay_format.STATUS_SATURATION, np.full(len(t), np.nan)))
    if reported is not None:
        sat_rows = reported
        notes.append("Saturation: PX4's multirotor_motor_limits (a motor at a limit).")
    elif replay_format.COMMAND_LOGGED in a:
        sat_rows = np.asarray(_saturation(logged, s, pwm).any(axis=1))
        notes.append(
            "Saturation: a logged command within 0.5 % of the config's limits "
            "(the log has no multirotor_motor_limits)."
        )
    else:
        sat_rows = np.zeros(len(t), dtype=bool)
    if sat_rows.any():
        _shade(pc, _merged(intervals(t, sat_rows), duration / 2000), PALETTE[3], 0.2)
    cmd_lines = []
    for i in range(m):
        src = _source(t, cmd=logged[:, i])
        cmd_lines.append(
            pc.line(
                "t",
                "cmd",
                source=src,
                color=PALETTE[i % len(PALETTE)],
                line_width=0.9,
                legend_label=f"rotor {i + 1}",
            )
        )
    _hover(pc, axes, cmd_lines, [("command", f"@cmd{{0.0}} {cmd_units.split(' ')[0]}")])
    pc.title.text = "motor commands (red bands: a motor at its limit, saturated)"

    # altitude and climb rate, attitude and body rates (measured, and the shown estimate)
    x = a[replay_format.MEASURED_X]
    x_key = replay_format.SMOOTHED_X if shown == "smoothed" else replay_format.ESTIMATE_X
    x_hat = a[x_key]
    setpoint = a.get(replay_format.SETPOINT_X, np.full_like(x, np.nan))
    panels = [ph, pp, pr, pc]
    groups = (
        ("altitude h (m)", ((3, "h", 1.0),), "{0.00} m"),
        ("climb rate v_h (m/s)", ((7, "v_h", 1.0),), "{0.00} m/s"),
        ("attitude (deg)", ((0, "φ roll", DEG), (1, "θ pitch", DEG), (2, "ψ yaw", DEG)), "{0.0}°"),
        (
            "body rates (deg/s)",
            ((4, "p roll", DEG), (5, "q pitch", DEG), (6, "r yaw", DEG)),
            "{0.0}°/s",
        ),
    )
    for ylabel, columns, fmt in groups:
        pg = _panel(axes, ylabel)
        traces = []
        for j, (col, label, factor) in enumerate(columns):
            c = PALETTE[j % len(PALETTE)]
            series = [(x, 1.2, "solid", "logged"), (x_hat, 0.8, "dashed", "EKF")]
            if np.isfinite(setpoint[:, col]).any():
                series.append((setpoint, 0.8, "dotted", "set-point"))
            for values, width, dash, what in series:
                line = pg.line(
                    "t",
                    "y",
                    source=_source(t, y=values[:, col] * factor),
                    color=c,
                    line_width=width,
                    line_dash=dash,
                    legend_label=f"{label} {what}",
                )
                if what == "logged":  # the hover reads the logged values
                    traces.append(line)
        _hover(pg, axes, traces, [("logged", "@y" + fmt)])
        pg.title.text = (
            f"{ylabel.split(' (')[0]}: logged (solid), {shown} EKF (dashed), PX4 set-point "
            "(dotted, where logged)"
        )
        panels.append(pg)
    if not np.isfinite(setpoint).any():
        notes.append("The log has no set-points (vehicle_attitude/rates/local_position_setpoint).")
    mode = _mode_panel(axes, t, a)
    if mode is None:
        notes.append("The log has no vehicle_status: no flight-mode or arming bands.")
    else:
        panels.append(mode)

    header = _replay_header(r, path, clock)
    body = (
        f"<h1>quadcap replay: {html.escape(header[0][1])}</h1>"
        + _header(header[1:])
        + "<h2>Fault events</h2>"
        + _events_table(s, clock)
        + "".join(f"<p class='note'>{html.escape(n)}</p>" for n in notes)
        + "<h2>Panels</h2><p class='note'>Drag to pan, wheel to zoom the time axis (linked), "
        "click a legend entry to hide its trace.</p>"
    )
    # below the panels, so that the first screen still shows them
    details = _outputs_table(s, clock) + _rotor_health_table(s)
    return _document(f"quadcap replay {path.name}", body, _layout(panels), details)


# ---------------------------------------------------------------- the fleet page


def fleet_row(path: Path, page: str) -> dict[str, Any]:
    """One fleet row of a results file: its summary only (no arrays read)."""
    with hdf5.open_results(path, KINDS, "RESULTS") as f:
        kind = hdf5.text_attr(f, hdf5.KIND)
        summary = hdf5.summary(f)
    row: dict[str, Any] = {"log": path.stem, "page": page, "kind": kind, "status": "ok"}
    if kind == replay_format.KIND:
        window = summary.get("window") or [math.nan, math.nan]
        events = summary.get("events", [])
        worst = min(events, key=lambda e: e["health"]) if events else None
        lost = summary.get("control_lost")
        row.update(
            log=(summary.get("log") or {}).get("log_name") or path.stem,
            duration=window[1] - window[0],
            estimate=summary.get("estimate", ""),
            events=len(events),
            worst=worst,
            capability_min=summary.get("capability_min"),
            status=f"control lost ({lost['reason']})" if lost else "ok",
        )
    return row


def fleet_html(rows: Sequence[dict[str, Any]]) -> str:
    """The fleet page of `fleet_row` rows (and error rows)."""
    table = []
    for row in rows:
        link = (
            (f"<a href='{html.escape(row['page'])}'>{html.escape(row['log'])}</a>", row["log"], 1)
            if row.get("page")
            else row["log"]
        )
        worst = row.get("worst")
        status = row["status"] if row["status"] != "error" else f"error: {row.get('error', '')}"
        duration = row.get("duration")
        table.append(
            (
                link,
                row.get("kind", ""),
                row.get("estimate", ""),
                (_num(duration, 1), duration if duration is not None else ""),
                (row.get("events", ""), row.get("events", "")),
                (worst["rotor"] if worst else "", worst["rotor"] if worst else ""),
                (
                    f"{worst['health']:.2f} [{worst['health_low']:.2f}, {worst['health_high']:.2f}]"
                    if worst
                    else "",
                    worst["health"] if worst else "",
                ),
                (_num(row.get("capability_min")), _num(row.get("capability_min"))),
                status,
            )
        )
    header = (
        "log",
        "kind",
        "estimate",
        "duration (s)",
        "events",
        "worst rotor",
        "its health [interval]",
        "least capability P",
        "status",
    )
    failed = sum(r["status"] == "error" for r in rows)
    body = (
        f"<h1>quadcap report: {len(rows)} results</h1>"
        + (f"<p class='error'>{failed} could not be assessed.</p>" if failed else "")
        + "<p class='note'>Click a column header to sort; a log's name opens its page. "
        "estimate: the one a replay's events, health and P come from (smoothed, or causal for a "
        "causal replay).</p>" + _table(header, table, "sortable")
    )
    return _document("quadcap fleet report", body)


# ---------------------------------------------------------------- simulation, epsilon, fit


def _simulation_page(path: Path) -> str:
    from bokeh.models import Range1d, Span

    r = sim.read(path)
    a, s, t = r.arrays, r.summary, r.time
    axes = _Axes(Range1d(float(t[0]), float(t[-1])), 0.0, "t (s)")
    marks = [
        (k, c)
        for k, c in (
            ("fault_onset", GREY),
            ("p_zero_time", PALETTE[3]),
            ("altitude_error_time", PALETTE[5]),
            ("crash_time", "#000000"),
        )
        if s.get(k) is not None
    ]

    def events(p: Any) -> None:
        for key, c in marks:
            p.add_layout(
                Span(
                    location=s[key],
                    dimension="height",
                    line_color=c,
                    line_dash="dashed",
                    line_width=1.2,
                )
            )

    fig3 = []
    for i, (name, unit) in enumerate(zip(STATES, STATE_UNITS, strict=True)):
        p = _panel(axes, f"{name} ({unit})", height=170)
        src = _source(t, y=a[sim.TRUTH_X][:, i], e=a[sim.ESTIMATE_X][:, i])
        lt = p.line(
            "t", "y", source=src, color=PALETTE[0], line_width=3, alpha=0.45, legend_label="truth"
        )
        p.line("t", "e", source=src, color="#000000", line_width=0.8, legend_label="EKF")
        _hover(p, axes, [lt], [("truth", "@y{0.0000}"), ("EKF", "@e{0.0000}")])
        events(p)
        fig3.append(p)
    fig4 = []
    pk = _panel(axes, "rotor health k (1 = healthy)", y_range=(-0.05, 1.1))
    lines = []
    for i in range(a[sim.TRUTH_K].shape[1]):
        c = PALETTE[i % len(PALETTE)]
        src = _source(t, k=a[sim.TRUTH_K][:, i], e=a[sim.ESTIMATE_K][:, i])
        pk.line(
            "t",
            "k",
            source=src,
            color=c,
            line_width=3,
            alpha=0.4,
            legend_label=f"rotor {i + 1} truth",
        )
        lines.append(
            pk.line("t", "e", source=src, color=c, line_width=1.0, legend_label=f"rotor {i + 1} k̂")
        )
    _hover(pk, axes, lines, [("k", "@k{0.000}"), ("k̂", "@e{0.000}")])
    fig4.append(pk)
    unit = r.units.get(sim.RHO_TRUE, "")
    pr = _panel(axes, f"ρ ({unit})")
    src = _source(t, true=a[sim.RHO_TRUE], exact=a[sim.RHO_EXACT], fit=a[sim.RHO_FIT])
    lr = pr.line(
        "t", "true", source=src, color="#333333", line_width=3, alpha=0.4, legend_label="ρ(k) true"
    )
    pr.line("t", "exact", source=src, color=PALETTE[2], line_width=1.2, legend_label="ρ̂ exact")
    pr.line(
        "t",
        "fit",
        source=src,
        color=PALETTE[5],
        line_width=1.2,
        line_dash="dashed",
        legend_label=f"ρ̂ fit ({r.assessment.get('fit_family', '')})",
    )
    _hover(
        pr,
        axes,
        [lr],
        [("true", "@true{0.0000}"), ("exact", "@exact{0.0000}"), ("fit", "@fit{0.0000}")],
    )
    fig4.append(pr)
    pp = _panel(axes, "capability P (1)", y_range=(-0.05, 1.05))
    src = _source(t, P=a[sim.P])
    lp = pp.line("t", "P", source=src, color=PALETTE[3], line_width=1.4, legend_label="P")
    _hover(pp, axes, [lp], [("P", "@P{0.000}")])
    fig4.append(pp)
    for p in fig4:
        events(p)
    legend = ", ".join(f"{k.replace('_', ' ')} {s[k]:.3f} s" for k, _ in marks)
    body = (
        f"<h1>quadcap simulate: {html.escape(path.name)}</h1>"
        + _summary_table(s)
        + (f"<p class='note'>Dashed vertical lines: {html.escape(legend)}.</p>" if marks else "")
        + "<h2>States: truth and EKF estimate (paper fig. 3), then the assessment (fig. 4)</h2>"
    )
    return _document(f"quadcap simulate {path.name}", body, _layout(fig3 + fig4))


def _epsilon_page(path: Path) -> str:
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    arrays, summary = epsilon_format.read(path)
    initial = np.linalg.norm(arrays["initial_error"], axis=1)
    final = arrays["final_error_norm"]
    p = figure(
        height=420,
        sizing_mode="stretch_width",
        tools="pan,wheel_zoom,box_zoom,reset,save",
        x_axis_label="initial error norm (raw state norm)",
        y_axis_label="final error norm (raw state norm)",
        y_axis_type="log",
    )
    p.toolbar.logo = None
    outcomes = (
        ("success", (arrays["success"] == 1), PALETTE[2], "circle"),
        ("failure", (arrays["success"] == 0) & (arrays["crashed"] == 0), PALETTE[1], "square"),
        ("crashed", arrays["crashed"] == 1, PALETTE[3], "x"),
    )
    for label, mask, color, marker in outcomes:
        if mask.any():
            src = ColumnDataSource(
                {
                    "x": initial[mask].astype(np.float32),
                    "y": np.maximum(final[mask], 1e-12).astype(np.float32),
                }
            )
            p.scatter(
                "x",
                "y",
                source=src,
                color=color,
                marker=marker,
                size=5,
                alpha=0.7,
                legend_label=f"{label} ({int(mask.sum())})",
            )
    p.add_tools(HoverTool(tooltips=[("initial", "@x{0.0000}"), ("final", "@y{0.0000}")]))
    if summary.get("tolerance_abs"):
        from bokeh.models import Span

        p.add_layout(
            Span(
                location=summary["tolerance_abs"],
                dimension="width",
                line_color=GREY,
                line_dash="dashed",
            )
        )
        p.title.text = "dashed: the success radius (tolerance x rho)"
    _legend_outside(p)
    body = (
        f"<h1>quadcap epsilon: {html.escape(path.name)}</h1>"
        + _summary_table(summary)
        + "<h2>Final against initial error of every trial</h2>"
    )
    return _document(f"quadcap epsilon {path.name}", body, p)


# Line dash and colour of each tau family: told apart by both.
_FIT_STYLE = {
    "quadratic": (PALETTE[0], "solid"),
    "double_exponential": (PALETTE[1], "dashed"),
    "fourier2": (PALETTE[5], "dotdash"),
}


def _fit_page(path: Path) -> str:
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    from quadcap import fitting

    samples, fits, settings = fit_format.read(path)
    units = str(settings.get("units", ""))
    p = figure(
        height=460,
        sizing_mode="stretch_width",
        tools="pan,wheel_zoom,box_zoom,reset,save",
        x_axis_label="τ = ∏ kᵢ (1)",
        y_axis_label=f"ρ ({units})",
    )
    p.toolbar.logo = None
    tau, rho = samples["tau"], samples["rho"]
    grid = np.linspace(float(tau.min()), float(tau.max()), 300)
    rows = []
    surrogate = fits.get(fitting.SURROGATE)
    if surrogate is not None and surrogate.get("grid") is not None:
        pred = fitting.multilinear_predict(
            surrogate["grid"], np.asarray(surrogate["coefficients"], float), samples["k"]
        )
        src = ColumnDataSource({"x": tau.astype(np.float32), "y": pred.astype(np.float32)})
        p.scatter(
            "x",
            "y",
            source=src,
            marker="x",
            size=6,
            color=PALETTE[2],
            alpha=0.7,
            legend_label=f"{fitting.SURROGATE} on k (R² {surrogate.get('r2', math.nan):.3f})",
        )
    for name, (color, dash) in _FIT_STYLE.items():
        fit = fits.get(name)
        if fit is None or not fit.get("converged", True):
            continue
        y = fitting.MODELS[name](grid, *np.ravel(fit["coefficients"]))
        p.line(
            grid,
            y,
            color=color,
            line_dash=dash,
            line_width=2.2,
            legend_label=f"{name} (R² {fit.get('r2', math.nan):.3f})",
        )
    exact = p.scatter(
        tau.astype(np.float32),
        rho.astype(np.float32),
        size=4,
        color="#000000",
        legend_label="exact",
    )  # drawn last: on top of the surrogate's crosses
    p.add_tools(HoverTool(renderers=[exact], tooltips=[("τ", "@x{0.000}"), ("ρ", "@y{0.0000}")]))
    _legend_outside(p)
    for name, fit in fits.items():
        rows.append(
            (
                name,
                str(fit.get("formula", "")),
                _num(fit.get("sse"), 4),
                _num(fit.get("r2"), 4),
                _num(fit.get("sse_heldout"), 4),
                _num(fit.get("r2_heldout"), 4),
            )
        )
    body = (
        f"<h1>quadcap fit-rho: {html.escape(path.name)}</h1>"
        + _table(("family", "formula", "SSE", "R²", "SSE held out", "R² held out"), rows)
        + _summary_table(settings)
        + "<h2>ρ against τ: exact margins and the fits</h2>"
    )
    return _document(f"quadcap fit-rho {path.name}", body, p)
