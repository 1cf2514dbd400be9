"""`quadcap.plotting.plot_results`: the paper's figures 3 and 4 in one image or two, at a given
dpi, written atomically; and `fitting.plot_fit`."""

from __future__ import annotations

import struct

import pytest
from quadcap import fitting, plotting
from quadcap.plotting import plot_results
from quadcap.scenario import simulate, write_results
from quadcap.schema import ConfigError

HOVER = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "h": 10.0}


def png_size(path) -> tuple[int, int]:
    """(width, height) from a PNG's signature and IHDR chunk (PNG spec, section 11.2.2)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82", f"{path} is truncated"
    return struct.unpack(">II", data[16:24])


def expected(size: tuple[float, float], dpi: float) -> tuple[int, int]:
    return round(size[0] * dpi), round(size[1] * dpi)


@pytest.fixture(scope="module")
def results(tmp_path_factory, paper_data):
    """A short paper-scenario run (fault and P = 0 inside it) and a run that crashes."""
    from quadcap.config import parse_config

    folder = tmp_path_factory.mktemp("runs")
    short = dict(paper_data, sim=dict(paper_data["sim"], duration=3.0))
    crash = dict(
        paper_data,
        sim=dict(paper_data["sim"], duration=8.0, initial_state=HOVER),
        faults=[{"rotor": 1, "step": {"at": 0.5, "to": 0.0}}],
    )
    paths = {}
    for name, data in (("paper", short), ("crash", crash)):
        config = parse_config(data)
        run = simulate(config, seed=1)
        paths[name] = folder / f"{name}.h5"
        write_results(run, paths[name])
        paths[f"{name}_summary"] = run.summary
    assert paths["paper_summary"]["p_zero_time"] is not None
    assert paths["crash_summary"]["crash_time"] is not None
    return paths


@pytest.mark.parametrize("dpi", [40, 72])
def test_one_image_has_the_size_of_its_dpi(results, tmp_path, dpi):
    out = tmp_path / "fig.png"
    assert plot_results(results["paper"], out, dpi=dpi) == [out]
    assert png_size(out) == expected(plotting.FIGSIZE_BOTH, dpi)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]  # no temporary file left


def test_separate_writes_figures_3_and_4(results, tmp_path):
    out = tmp_path / "run.png"
    paths = plot_results(results["paper"], out, dpi=50, separate=True)
    assert paths == [tmp_path / "run-fig3.png", tmp_path / "run-fig4.png"]
    assert png_size(paths[0]) == expected(plotting.FIGSIZE_FIG3, 50)
    assert png_size(paths[1]) == expected(plotting.FIGSIZE_FIG4, 50)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run-fig3.png", "run-fig4.png"]


def test_a_crashed_run_plots(results, tmp_path):
    sizes = [plotting.FIGSIZE_BOTH, plotting.FIGSIZE_FIG3, plotting.FIGSIZE_FIG4]
    paths = plot_results(results["crash"], tmp_path / "crash.png", 40)
    paths += plot_results(results["crash"], tmp_path / "crash.png", 40, separate=True)
    assert [png_size(path) for path in paths] == [expected(size, 40) for size in sizes]
    assert len(list(tmp_path.iterdir())) == 3


def test_an_existing_image_is_replaced_whole(results, tmp_path):
    out = tmp_path / "fig.png"
    out.write_bytes(b"old")
    plot_results(results["paper"], out, dpi=30)
    assert png_size(out) == expected(plotting.FIGSIZE_BOTH, 30)


def test_a_failed_write_leaves_nothing(results, tmp_path):
    """An unknown format fails inside savefig, after the temporary file exists."""
    with pytest.raises(ValueError, match="not supported"):
        plot_results(results["paper"], tmp_path / "fig.nosuchformat", dpi=30)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("dpi", [0, -5, 5000])
def test_bad_dpi_is_refused_before_writing(results, tmp_path, dpi):
    with pytest.raises(ConfigError, match="dpi"):
        plot_results(results["paper"], tmp_path / "fig.png", dpi=dpi)
    assert list(tmp_path.iterdir()) == []


def test_fit_plot_is_a_png_of_its_dpi(tmp_path):
    def margin(k):
        return k.min(axis=1) - 0.3

    result = fitting.fit_rho(margin, 4, samples=20, seed=3, grid_levels=3)
    out = tmp_path / "fit.png"
    plotting.plot_fit(result, str(out), "title", "ACAI", units="N, N m", dpi=50)
    assert png_size(out) == expected(plotting.FIT_FIGSIZE, 50)
    assert [p.name for p in tmp_path.iterdir()] == ["fit.png"]  # no temporary file left


def _drawn(monkeypatch) -> list:
    """The figures `plotting` saves, kept open for inspection (their files still written)."""
    figures = []
    save = plotting.save_figure

    def keep(fig, path, dpi):
        figures.append(fig)
        save(fig, path, dpi)

    monkeypatch.setattr(plotting, "save_figure", keep)
    monkeypatch.setattr("matplotlib.pyplot.close", lambda fig=None: None)
    return figures


def test_fit_plot_tells_the_fits_apart(tmp_path, monkeypatch):
    """Each tau fit its own colour and line style; the exact margins drawn above the
    surrogate's crosses."""
    from matplotlib.colors import to_hex

    figures = _drawn(monkeypatch)

    def margin(k):
        return k.min(axis=1) - 0.3

    result = fitting.fit_rho(margin, 4, samples=20, seed=3, grid_levels=3)
    plotting.plot_fit(result, str(tmp_path / "fit.png"), "title", "ACAI", dpi=30)
    ax = figures[0].axes[0]
    fits = [ln for ln in ax.get_lines() if ln.get_label().split(" ")[0] in fitting.PAPER_FAMILIES]
    assert len(fits) == sum(result.fits[n].converged for n in fitting.PAPER_FAMILIES) >= 2
    styles = {(to_hex(ln.get_color()), ln.get_linestyle()) for ln in fits}
    assert len({c for c, _ in styles}) == len(fits) and len({s for _, s in styles}) == len(fits)
    exact, crosses = (
        next(c for c in ax.collections if c.get_label() == label)
        for label in (
            "exact",
            next(c.get_label() for c in ax.collections if "on k" in c.get_label()),
        )
    )
    assert exact.get_zorder() > crosses.get_zorder()


def test_simulation_legend_colours_match_the_traces(results, tmp_path, monkeypatch):
    """Figure 4's rotor legend: each entry's lines in the colour of that rotor's traces."""
    from matplotlib.colors import to_hex

    figures = _drawn(monkeypatch)
    plot_results(results["paper"], tmp_path / "run.png", dpi=30, separate=True)
    ax_k = figures[1].axes[0]
    m = 4  # the paper quadrotor: truth then estimate of each rotor, before the event lines
    traces = [to_hex(ln.get_color()) for ln in ax_k.get_lines()[: 2 * m]]
    legend = ax_k.get_legend()
    entries = [
        (t.get_text(), h)
        for t, h in zip(legend.get_texts(), legend.legend_handles, strict=True)
        if t.get_text().startswith("rotor ")
    ]
    assert [text for text, _ in entries] == [f"rotor {i + 1}" for i in range(m)]
    for i, (_, handle) in enumerate(entries):
        assert to_hex(handle.get_color()) == traces[2 * i] == traces[2 * i + 1]
