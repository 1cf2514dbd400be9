"""Figures of a results file of `quadcap simulate`: the paper's figure 3 (true and estimated
states, each with its estimation error) and figure 4 (rotor health, rho_hat and the capability P
over time), in one image or as two files; of `quadcap replay`: rotor health with the fault
events, rho_hat, P and the motor commands of the log."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcap.airframe import STATE_UNITS, STATES
from quadcap.config import SURROGATE
from quadcap.fitting import PAPER_FAMILIES, FitResult, predict
from quadcap.formats import hdf5
from quadcap.formats import replay as replay_format
from quadcap.formats import simulation as sim
from quadcap.formats.hdf5 import atomic_path
from quadcap.schema import ConfigError

# ---------------------------------------------------------------- reading the results file


@dataclass(frozen=True)
class _Run:
    """What the figures need of one simulated run (time along axis 0 of every array)."""

    t: np.ndarray
    states: list[str]  # state names, the columns of x
    state_units: list[str]
    x: np.ndarray
    x_hat: np.ndarray
    k: np.ndarray
    k_hat: np.ndarray
    capability: np.ndarray
    rho_fit: np.ndarray
    rho_exact: np.ndarray
    rho_true: np.ndarray
    rho_units: str
    measure: str  # "recovery" or "acai"
    fit_family: str
    summary: dict[str, Any]


# Spans of rows a figure reads of a long file (the envelope of each, formats.simulation.read):
# more than the pixel columns of a panel at the default resolution.
ENVELOPE = 2000


def _read_run(results: str | Path) -> _Run:
    r = sim.read(results, "RESULTS", envelope=ENVELOPE)
    a = r.arrays
    return _Run(
        t=r.time,
        states=list(STATES),
        state_units=list(STATE_UNITS),
        x=a[sim.TRUTH_X],
        x_hat=a[sim.ESTIMATE_X],
        k=a[sim.TRUTH_K],
        k_hat=a[sim.ESTIMATE_K],
        capability=a[sim.P],
        rho_fit=a[sim.RHO_FIT],
        rho_exact=a[sim.RHO_EXACT],
        rho_true=a[sim.RHO_TRUE],
        rho_units=r.units[sim.RHO_TRUE],
        measure=str(r.assessment.get("measure", "")),
        fit_family=str(r.assessment.get("fit_family", "")),
        summary=r.summary,
    )


# ---------------------------------------------------------------- drawing

# Figure sizes in inches; an image is (width * dpi) x (height * dpi) pixels.
FIGSIZE_BOTH = (17.0, 9.5)
FIGSIZE_FIG3 = (10.5, 9.5)
FIGSIZE_FIG4 = (8.0, 9.5)
DPI_RANGE = (20, 1000)

_SYMBOLS = {
    "phi": r"\phi",
    "theta": r"\theta",
    "psi": r"\psi",
    "h": "h",
    "p": "p",
    "q": "q",
    "r": "r",
    "v_h": "v_h",
}
# Truth wide and light, estimate thin and dark on top: both stay readable where they coincide
# (errors of 1e-3 rad) and where they oscillate fast, which dashes do not.
_TRUTH: dict[str, Any] = {"color": "tab:blue", "linewidth": 3.0, "alpha": 0.45}
_ESTIMATE: dict[str, Any] = {"color": "black", "linewidth": 0.7}
_ERROR: dict[str, Any] = {"color": "tab:brown", "linewidth": 0.7}
# Marks the linear part of an error strip that is logarithmic beyond it.
_LINEAR_BAND: dict[str, Any] = {"color": "0.92", "linewidth": 0}
_LINEAR_LABEL = "error axis linear (log beyond)"
# Summary key, colour, line style and legend label of each event line.
_EVENTS: tuple[tuple[str, str, Any, str], ...] = (
    ("fault_onset", "0.35", ":", "fault onset"),
    ("p_zero_time", "tab:red", "--", "P = 0"),
    ("altitude_error_time", "tab:purple", "-.", "|h error| > 1 m"),
    ("crash_time", "black", "-", "crash"),
)


def _style(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A line style with some of its properties changed."""
    return base | changes


def _event_handles(summary: dict[str, Any]) -> list[Any]:
    from matplotlib.lines import Line2D

    return [
        Line2D([], [], color=color, linestyle=style, linewidth=1.0, label=f"{label} ({t:.3g} s)")
        for key, color, style, label in _EVENTS
        if (t := summary.get(key)) is not None
    ]


def _finish(axes: Any, run: _Run) -> None:
    """Event lines, grid and time limits on every panel (crash may lie one step past the data)."""
    t0 = float(run.t[0])
    t_end = max(float(run.t[-1]), run.summary.get("crash_time") or 0.0)
    t_end += 0.01 * (t_end - t0)  # a crash line at the last instant stays visible
    for ax in np.ravel(axes):
        for key, color, style, _ in _EVENTS:
            t = run.summary.get(key)
            if t is not None:
                ax.axvline(t, color=color, linestyle=style, linewidth=1.0)
        ax.grid(alpha=0.3)
        ax.set_xlim(t0, t_end)


def _title(run: _Run) -> str:
    name, seed = run.summary.get("airframe", ""), run.summary.get("seed")
    return f"{name}, seed {seed}" if seed is not None else name


def _error_scale(ax: Any, error: np.ndarray, run: _Run) -> bool:
    """An error strip linear up to the size of the error while control holds (until the
    altitude error passes 1 m or the crash) and logarithmic beyond, when the error after the
    loss of control is much larger: both then stay readable (1e-3 rad before, 0.2 rad after).
    Returns whether the strip has the two scales (its linear part shaded)."""
    lost = run.summary.get("altitude_error_time") or run.summary.get("crash_time")
    held = np.abs(error[run.t < lost] if lost is not None else error)
    small = float(np.percentile(held, 99)) if held.size else 0.0
    large = float(np.abs(error).max())
    if small > 0.0 and large > 10.0 * small:
        small, large = float(f"{small:.0e}"), float(f"{large:.0e}")  # one significant digit
        ax.set_yscale("symlog", linthresh=small, linscale=1.5)
        ax.set_yticks(
            [-large, -small, 0.0, small, large],
            [f"{-large:g}", f"{-small:g}", "0", f"{small:g}", f"{large:g}"],
        )
        ax.minorticks_off()
        ax.axhspan(-small, small, **_LINEAR_BAND)
        return True
    return False


def _draw_states(fig: Any, run: _Run) -> None:
    """Paper figure 3: each state, truth wide and estimate thin, its error in a strip below."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    rows = (len(run.states) + 1) // 2
    axes = fig.subplots(2 * rows, 2, sharex=True, gridspec_kw={"height_ratios": [3, 1.4] * rows})
    two_scales = False
    for i, (name, unit) in enumerate(zip(run.states, run.state_units, strict=True)):
        ax, err = axes[2 * (i % rows), i // rows], axes[2 * (i % rows) + 1, i // rows]
        s = _SYMBOLS.get(name, name)
        ax.plot(run.t, run.x[:, i], **_TRUTH)
        ax.plot(run.t, run.x_hat[:, i], **_ESTIMATE)
        ax.set_ylabel(f"${s}$ ({unit})")
        e = run.x_hat[:, i] - run.x[:, i]
        err.plot(run.t, e, **_ERROR)
        two_scales |= _error_scale(err, e, run)
        err.axhline(0.0, color="0.5", linewidth=0.6)
        err.set_ylabel(rf"$\hat{{{s}}}-{s}$" + f"\n({unit})", fontsize=8)
        err.tick_params(axis="y", labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    _finish(axes, run)
    handles = [
        Line2D([], [], label="truth", **_TRUTH),
        Line2D([], [], label="EKF estimate", **_ESTIMATE),
        Line2D([], [], label="estimate - truth", **_ERROR),
        *([Patch(label=_LINEAR_LABEL, **_LINEAR_BAND)] if two_scales else []),
        *_event_handles(run.summary),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(f"States: truth and EKF estimate (paper fig. 3); {_title(run)}")


def _draw_assessment(fig: Any, run: _Run) -> None:
    """Paper figure 4: rotor health k and k_hat, the margin rho and its estimates, capability P."""
    import matplotlib.pyplot as plt
    from matplotlib.legend_handler import HandlerTuple
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax_k, ax_dk, ax_rho, ax_p = fig.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1, 3, 2.2]}
    )
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    outside = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 8}
    for i in range(run.k.shape[1]):
        c = colors[i % len(colors)]
        ax_k.plot(run.t, run.k[:, i], **(_TRUTH | {"color": c}))
        ax_k.plot(run.t, run.k_hat[:, i], **(_ESTIMATE | {"color": c, "linewidth": 0.9}))
        ax_dk.plot(run.t, run.k_hat[:, i] - run.k[:, i], color=c, linewidth=0.7)
    two_scales = _error_scale(ax_dk, run.k_hat - run.k, run)
    ax_k.set_ylabel("rotor health $k$\n(1 = healthy)")
    ax_k.set_ylim(-0.05, 1.1)
    # One entry per rotor in its colour, its truth (wide) and estimate (thin) side by side:
    # the legend's lines look like the traces.
    rotors: list[Any] = [
        (
            Line2D([], [], **_style(_TRUTH, color=colors[i % len(colors)])),
            Line2D([], [], **_style(_ESTIMATE, color=colors[i % len(colors)], linewidth=0.9)),
        )
        for i in range(run.k.shape[1])
    ]
    labels = [f"rotor {i + 1}" for i in range(run.k.shape[1])]
    if two_scales:
        rotors.append(Patch(**_LINEAR_BAND))
        labels.append(_LINEAR_LABEL.replace(" (", "\n("))
    ax_k.legend(
        rotors,
        labels,
        handler_map={tuple: HandlerTuple(ndivide=None, pad=0.6)},
        title="wide: $k$ truth\nthin: $\\hat k$ EKF",
        title_fontsize=8,
        **outside,
    )
    ax_dk.axhline(0.0, color="0.5", linewidth=0.6)
    ax_dk.set_ylabel(r"$\hat k - k$" + "\n(1)", fontsize=8)
    ax_dk.tick_params(axis="y", labelsize=7)

    ax_rho.plot(run.t, run.rho_true, label=r"$\rho(k)$ true", **(_TRUTH | {"color": "0.2"}))
    ax_rho.plot(run.t, run.rho_exact, color="tab:green", linewidth=0.9, label=r"$\hat\rho$ exact")
    fit = f"fit ({run.fit_family})" if run.fit_family else "fit"
    ax_rho.plot(
        run.t,
        run.rho_fit,
        color="tab:olive",
        linewidth=0.9,
        linestyle="--",
        label=rf"$\hat\rho$ {fit}",
    )
    ax_rho.axhline(0.0, color="0.5", linewidth=0.6)
    unit = run.rho_units.replace(" (", "\n(", 1) if run.rho_units else "1"
    measure = {"acai": "ACAI"}.get(run.measure, run.measure)
    ax_rho.set_ylabel(f"{measure} margin $\\rho$\n{unit}", fontsize=9)
    ax_rho.legend(**outside)

    ax_p.plot(run.t, run.capability, color="tab:red", linewidth=1.2)
    ax_p.set_ylabel("capability $P$\n(dimensionless)")
    ax_p.set_ylim(-0.05, 1.05)
    ax_p.set_xlabel("t (s)")
    ax_p.legend(handles=_event_handles(run.summary), title="events", title_fontsize=8, **outside)
    _finish((ax_k, ax_dk, ax_rho, ax_p), run)
    fig.suptitle(f"Assessment (paper fig. 4); {_title(run)}")


def _check_dpi(dpi: float) -> None:
    lo, hi = DPI_RANGE
    if not lo <= dpi <= hi:
        raise ConfigError(f"dpi: expected a number from {lo} to {hi}, got {dpi:g}")


def save_figure(fig: Any, path: str | Path, dpi: float) -> None:
    """Writes `fig` through a temporary file in the same folder renamed into place, so that no
    reader sees a partial image and an error leaves nothing behind. The format follows the
    suffix (PNG without one)."""
    _check_dpi(dpi)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix[1:].lower() or "png")


# The formats matplotlib's Agg backend writes (the suffix of an image file chooses one).
IMAGE_FORMATS = (
    "png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp", "pgf",
)  # fmt: skip


def check_image_suffix(path: str | Path, option: str) -> None:
    """ConfigError naming `option` when `path`'s suffix is not an image format (none: PNG)."""
    suffix = Path(path).suffix[1:].lower()
    if suffix and suffix not in IMAGE_FORMATS:
        raise ConfigError(
            f"{option}: {Path(path).name} is not an image file name (suffix .{suffix}; "
            f"allowed: {', '.join('.' + f for f in IMAGE_FORMATS)})"
        )


def figure_paths(output: str | Path, separate: bool) -> list[Path]:
    """The files `plot_results` writes: `output`, or its -fig3 and -fig4 siblings."""
    output = Path(output)
    if not separate:
        return [output]
    suffix = output.suffix or ".png"
    return [output.with_name(f"{output.stem}-{tag}{suffix}") for tag in ("fig3", "fig4")]


def plot_results(
    results: str | Path, output: str | Path, dpi: float = 150, separate: bool = False
) -> list[Path]:
    """Draws the figures of `results` (an HDF5 file of `quadcap simulate`, or of `quadcap
    replay`: then `plot_replay`) at `dpi` dots per
    inch: both in one image `output`, or with `separate` the paper's figure 3 in
    `<stem>-fig3<suffix>` and figure 4 in `<stem>-fig4<suffix>` next to `output`. The format
    follows the suffix (PNG without one). Returns the paths written."""
    _check_dpi(dpi)
    if results_kind(results) == replay_format.KIND:
        if separate:
            raise ConfigError("separate: a replay file has one figure")
        return [plot_replay(results, output, dpi)]
    run = _read_run(results)
    output = Path(output)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []
    try:
        if separate:
            for path, size, draw in zip(
                figure_paths(output, True),
                (FIGSIZE_FIG3, FIGSIZE_FIG4),
                (_draw_states, _draw_assessment),
                strict=True,
            ):
                fig = plt.figure(figsize=size, layout="constrained")
                figures.append((fig, path))
                draw(fig, run)
        else:
            fig = plt.figure(figsize=FIGSIZE_BOTH, layout="constrained")
            figures.append((fig, output))
            left, right = fig.subfigures(1, 2, width_ratios=[FIGSIZE_FIG3[0], FIGSIZE_FIG4[0]])  # type: ignore[misc]
            _draw_states(left, run)
            _draw_assessment(right, run)
        for fig, path in figures:
            save_figure(fig, path, dpi)
    finally:
        for fig, _ in figures:
            plt.close(fig)
    return [path for _, path in figures]


def results_kind(results: str | Path) -> str:
    with hdf5.open_results(results, (sim.KIND, replay_format.KIND), "RESULTS") as f:
        return hdf5.text_attr(f, hdf5.KIND)


REPLAY_FIGSIZE = (11.0, 14.0)  # inches


@dataclass(frozen=True)
class ReplaySeries:
    """The estimate a replay figure shows: the one its summary's events and intervals come
    from (`estimate`, smoothed unless the replay was causal), and the other one's k_hat for
    comparison (None: the file holds only one)."""

    estimate: str
    k: np.ndarray
    capability: np.ndarray
    rho_exact: np.ndarray
    rho_fit: np.ndarray
    other_k: np.ndarray | None


def replay_series(r: Any) -> ReplaySeries:
    """The series of a read replay file (formats.replay) that its figure shows."""
    a = r.arrays
    smoothed = r.summary.get("estimate") == "smoothed" and replay_format.SMOOTHED_K in a
    if smoothed:
        return ReplaySeries(
            "smoothed",
            a[replay_format.SMOOTHED_K],
            a[replay_format.SMOOTHED_P],
            a[replay_format.SMOOTHED_RHO_EXACT],
            a[replay_format.SMOOTHED_RHO_FIT],
            a[replay_format.ESTIMATE_K],
        )
    return ReplaySeries(
        "causal",
        a[replay_format.ESTIMATE_K],
        a[replay_format.P],
        a[replay_format.RHO_EXACT],
        a[replay_format.RHO_FIT],
        a.get(replay_format.SMOOTHED_K),
    )


def plot_replay(results: str | Path, output: str | Path, dpi: float = 150) -> Path:
    """One image of a replay file: k_hat per rotor with its fault events shaded (and listed in
    the legend, clear of the traces), rho_hat (exact and fitted) with the intervals of
    infeasible hover, the capability P, the logged motor commands, the altitude and climb
    rate, roll and pitch, and yaw (logged). The estimate is the summary's (replay_series),
    named in the title; the other estimate's k_hat is drawn faint and dotted. Returns the
    path written."""
    _check_dpi(dpi)
    r = replay_format.read(results, envelope=ENVELOPE)
    a, t, summary = r.arrays, r.time, r.summary
    shown = replay_series(r)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig = plt.figure(figsize=REPLAY_FIGSIZE, layout="constrained")
    try:
        ax_k, ax_rho, ax_p, ax_cmd, ax_h, ax_att, ax_yaw = fig.subplots(
            7, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.6, 2, 2, 2, 1.6]}
        )
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        outside = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 8}
        k_hat = shown.k
        logged = a.get(replay_format.COMMAND_LOGGED, a[replay_format.COMMAND_F])
        for i in range(k_hat.shape[1]):
            c = colors[i % len(colors)]
            ax_k.plot(t, k_hat[:, i], color=c, linewidth=0.8, label=f"rotor {i + 1}")
            ax_cmd.plot(t, logged[:, i], color=c, linewidth=0.6)
        handles, labels = ax_k.get_legend_handles_labels()
        if shown.other_k is not None:
            for i in range(k_hat.shape[1]):
                c = colors[i % len(colors)]
                ax_k.plot(t, shown.other_k[:, i], color=c, linewidth=0.6, alpha=0.35, ls=":")
            other = "causal" if shown.estimate == "smoothed" else "smoothed"
            handles.append(plt.Line2D([], [], color="0.4", linewidth=0.6, alpha=0.6, ls=":"))
            labels.append(f"{other} (dotted)")
        events = summary.get("events", [])
        for e in events:
            c = colors[(e["rotor"] - 1) % len(colors)]
            end = e["end"] if e["end"] is not None else float(t[-1])
            ax_k.axvspan(e["onset"], end, color=c, alpha=0.15, linewidth=0)
        for e in events[:EVENTS_LISTED]:  # in the legend, not on the traces
            c = colors[(e["rotor"] - 1) % len(colors)]
            handles.append(Patch(color=c, alpha=0.3, linewidth=0))
            labels.append(f"rotor {e['rotor']} at {e['onset']:.1f} s: {e['health']:.2f}")
        if len(events) > EVENTS_LISTED:
            handles.append(Patch(color="none"))
            labels.append(f"+ {len(events) - EVENTS_LISTED} more events")
        ax_k.set_ylabel(r"rotor health $\hat k$" + "\n(1 = healthy)")
        ax_k.set_ylim(-0.05, 1.1)
        ax_k.legend(handles, labels, title="shaded: fault events", title_fontsize=8, **outside)

        ax_rho.plot(
            t,
            shown.rho_exact,
            color="tab:green",
            linewidth=0.9,
            label=r"$\hat\rho$ exact",
        )
        fit = r.assessment.get("fit_family", "")
        ax_rho.plot(
            t,
            shown.rho_fit,
            color="tab:olive",
            linewidth=0.9,
            linestyle="--",
            label=rf"$\hat\rho$ fit ({fit})",
        )
        for lo, hi in summary.get("hover_infeasible", []):
            ax_rho.axvspan(lo, hi, color="tab:red", alpha=0.2, linewidth=0)
        ax_rho.axhline(0.0, color="0.5", linewidth=0.6)
        unit = r.units.get(replay_format.RHO_EXACT, "").replace(" (", "\n(", 1)
        measure = {"acai": "ACAI"}.get(str(r.assessment.get("measure", "")), "recovery")
        ax_rho.set_ylabel(f"{measure} margin $\\rho$\n{unit}", fontsize=9)
        ax_rho.legend(title="red: hover infeasible", title_fontsize=8, **outside)

        ax_p.plot(t, shown.capability, color="tab:red", linewidth=0.9)
        ax_p.set_ylabel("capability $P$\n(dimensionless)")
        ax_p.set_ylim(-0.05, 1.05)
        units = r.units.get(replay_format.COMMAND_LOGGED, "N")
        ax_cmd.set_ylabel(f"motor commands\n{units}")

        x = a[replay_format.MEASURED_X]
        deg = 180.0 / np.pi
        ax_h.plot(t, x[:, 3], color="tab:blue", linewidth=0.9, label="altitude $h$ (m)")
        ax_h.set_ylabel("altitude $h$ (m)")
        ax_v = ax_h.twinx()
        ax_v.plot(t, x[:, 7], color="tab:orange", linewidth=0.7, label="climb rate $v_h$ (m/s)")
        ax_v.set_ylabel("climb rate $v_h$ (m/s)", color="tab:orange", fontsize=9)
        ax_v.tick_params(axis="y", labelcolor="tab:orange", labelsize=8)
        ax_h.legend(
            [*ax_h.get_lines(), *ax_v.get_lines()],
            ["altitude $h$ (m)", "climb rate $v_h$ (m/s)"],
            bbox_to_anchor=(1.08, 1.0),
            loc="upper left",
            fontsize=8,
        )
        for col, name, c in ((0, r"roll $\phi$", "tab:blue"), (1, r"pitch $\theta$", "tab:orange")):
            ax_att.plot(t, x[:, col] * deg, color=c, linewidth=0.8, label=name)
        ax_att.set_ylabel("attitude (deg)")
        ax_att.legend(**outside)
        ax_yaw.plot(t, x[:, 2] * deg, color="tab:purple", linewidth=0.8, label=r"yaw $\psi$")
        ax_yaw.set_ylabel("yaw $\\psi$ (deg)")
        ax_yaw.set_xlabel("t (s of the log clock)")
        for ax in (ax_k, ax_rho, ax_p, ax_cmd, ax_h, ax_att, ax_yaw):
            ax.grid(alpha=0.3)
            ax.set_xlim(float(t[0]), float(t[-1]))
        log = Path(str(r.attrs.get(replay_format.IDENTITY_PREFIX + "file", ""))).name
        fig.suptitle(
            f"Replay of {log}; {summary.get('airframe', '')}; {shown.estimate} estimate "
            "(events, P and rho_hat from it)"
        )
        save_figure(fig, output, dpi)
    finally:
        plt.close(fig)
    return Path(output)


EVENTS_LISTED = 8  # fault events named in the replay figure's legend


FIT_FIGSIZE = (9.0, 4.5)  # inches: an image of (9 dpi) x (4.5 dpi) pixels
# The paper's three tau fits, told apart by colour, line style and width where they coincide.
_FIT_STYLES: tuple[dict[str, Any], ...] = (
    {"color": "tab:blue", "linestyle": "-", "linewidth": 2.6, "alpha": 0.7},
    {"color": "tab:orange", "linestyle": "--", "linewidth": 1.6},
    {"color": "tab:purple", "linestyle": ":", "linewidth": 1.8},
)


def plot_fit(
    result: FitResult, path: str, title: str, ylabel: str, units: str = "", dpi: float = 120
) -> None:
    """rho against tau with the fitted curves (and the surrogate's predictions), as an image
    written atomically; `units` (of rho) goes on the y axis, the legend to the right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=FIT_FIGSIZE, layout="constrained")
    try:
        t = np.linspace(float(result.tau.min()), float(result.tau.max()), 300)
        for name, style in zip(PAPER_FAMILIES, _FIT_STYLES, strict=False):
            fit = result.fits[name]
            if fit.converged:
                ax.plot(t, predict(fit, t), label=f"{name} ($R^2$ {fit.r2:.3f})", **style)
        fit = result.fits[SURROGATE]
        ax.scatter(
            result.tau,
            predict(fit, result.tau, result.k),
            s=14,
            marker="x",
            linewidths=0.8,
            color="tab:green",
            zorder=2,
            label=f"{SURROGATE} on k ($R^2$ {fit.r2:.3f})",
        )
        ax.scatter(  # last and on top: the crosses do not hide the exact margins
            result.tau, result.rho, s=9, color="black", zorder=3, label="exact"
        )
        ax.set_xlabel(r"$\tau = \prod_i k_i$ (dimensionless)")
        ax.set_ylabel(f"{ylabel}\n({units})" if units else ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        save_figure(fig, path, dpi)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------- airframe top views

AIRFRAME_FIGSIZE = (4.2, 4.2)  # inches
SPIN_COLOURS = {1: "tab:blue", -1: "tab:orange"}  # CCW, CW


def airframe_signature(airframe: Any) -> str:
    """What an airframe figure shows, as text (stored in the PNG's Description, so a test can
    tell whether a committed figure is current): name, then angle, arm and spin per rotor."""
    rotors = "; ".join(f"{r.angle:g} {r.arm:g} {r.spin:+d}" for r in airframe.rotors)
    return f"quadcap airframe {airframe.name}: {rotors}"


def plot_airframe(airframe: Any, output: str | Path, dpi: float = 100) -> Path:
    """A top view of the airframe (forward up, right to the right): each rotor's number at its
    position, its turning sense seen from above as colour and arrow; rotors that share a
    position (coaxial) are listed together."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch

    from quadcap.config import spin_name

    groups: dict[tuple[float, float], list[int]] = {}
    for i, r in enumerate(airframe.rotors):
        a = np.radians(r.angle)
        key = (round(float(r.arm * np.sin(a)), 9), round(float(r.arm * np.cos(a)), 9))
        groups.setdefault(key, []).append(i)
    reach = max((r.arm for r in airframe.rotors), default=1.0) or 1.0
    size = 0.28 * reach
    fig, ax = plt.subplots(figsize=AIRFRAME_FIGSIZE, layout="constrained")
    try:
        for (x, y), members in groups.items():
            ax.plot([0, x], [0, y], color="0.5", lw=3, zorder=1)
            radius = size
            for j, i in enumerate(members):
                spin = airframe.rotors[i].spin
                colour = SPIN_COLOURS[spin]
                r_j = radius * (1.0 - 0.3 * j)
                ax.add_patch(Circle((x, y), r_j, fill=False, color=colour, lw=1.5, zorder=2))
                # an arrow along the top of the circle in the rotor's turning sense
                sense = 1 if spin > 0 else -1  # CCW: leftwards over the top
                top = (x, y + r_j)
                ax.add_patch(
                    FancyArrowPatch(
                        (top[0] + 0.35 * r_j * sense, top[1]),
                        (top[0] - 0.35 * r_j * sense, top[1]),
                        arrowstyle="-|>",
                        mutation_scale=10,
                        color=colour,
                        zorder=3,
                    )
                )
            label = " / ".join(f"{i + 1} {spin_name(airframe.rotors[i].spin)}" for i in members)
            ax.text(x, y, label, ha="center", va="center", fontsize=8, weight="bold", zorder=4)
        ax.annotate(
            "", xy=(0, 0.45 * reach), xytext=(0, 0), arrowprops={"arrowstyle": "->", "lw": 1.5}
        )
        ax.text(0, 0.5 * reach, "forward", ha="center", va="bottom", fontsize=7)
        lim = 1.45 * reach
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{airframe.name}: rotor number and turning sense seen from above", fontsize=8)
        handles = [
            plt.Line2D([], [], color=c, lw=1.5, label=f"spin {s:+d} ({spin_name(s)})")
            for s, c in SPIN_COLOURS.items()
        ]
        ax.legend(handles=handles, loc="lower center", fontsize=7, ncol=2, frameon=False)
        path = Path(output)
        metadata = {"Description": airframe_signature(airframe), "Software": None}
        _check_dpi(dpi)
        fmt = path.suffix[1:].lower() or "png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=fmt, metadata=metadata if fmt == "png" else None)
    finally:
        plt.close(fig)
    return path
