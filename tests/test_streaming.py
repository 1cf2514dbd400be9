"""Long simulations stream to their results file a stretch of steps at a time: the
stretches are the whole run cut in pieces, the streamed file equals the one written from memory,
the summary built stretch by stretch equals one computed from the whole arrays, and memory does
not grow with the duration."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections import namedtuple

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from quadcap import _core, scenario
from quadcap.cli import main
from quadcap.config import parse_config
from quadcap.scenario import build_spec, plan, simulate, write_results
from quadcap.schema import packaged_config, read_yaml

HOVER = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "h": 10.0}
FIELDS = (
    "time",
    "x",
    "k",
    "x_hat",
    "d_hat",
    "k_hat",
    "f_c",
    "capability",
    "rho_fit",
    "rho_exact",
    "rho_true",
    "process_noise",
    "measurement_noise",
)


def _pieces(spec, sizes, seed=3):
    loop = _core.ScenarioRun(spec, seed)
    out = []
    for size in sizes:
        out.append(loop.advance(size))
    while not loop.done:
        out.append(loop.advance(777))
    return loop, out


@pytest.mark.parametrize(
    ("name", "faults"),
    [
        ("paper", [{"rotor": 1, "step": {"at": 0.5, "to": 0.0}}]),  # crashes
        ("hexa-scenario", None),  # the bounded QP's warm start carries over between stretches
    ],
)
def test_stretches_are_the_whole_run_in_pieces(paper, name, faults):
    if name == "paper":
        config = paper(sim={"duration": 8.0, "initial_state": HOVER}, faults=faults)
    else:
        data = read_yaml(packaged_config(f"{name}.yaml"))
        data["sim"]["duration"] = 2.0
        config = parse_config(data)
    spec = build_spec(plan(config))
    whole = _core.ScenarioRun(spec, 3).advance(spec.steps)
    loop, pieces = _pieces(spec, [0, 1, 1023, 1024, 5])
    for f in FIELDS:
        joined = np.concatenate([np.asarray(getattr(p, f)) for p in pieces])
        np.testing.assert_array_equal(joined, np.asarray(getattr(whole, f)), err_msg=f)
    last = pieces[-1]
    assert loop.done and loop.steps_done == len(whole.time)
    assert last.margin_calls == whole.margin_calls
    assert list(last.margin_refills) == list(whole.margin_refills)
    if name == "paper":
        assert whole.crash_reason and last.crash_time == whole.crash_time
        assert len(whole.time) < spec.steps  # the crash ends the run early
    assert len(loop.advance(100).time) == 0  # done: nothing more


def _reference_summary(time, x, k, k_hat, p, onset, h_ref, settle=0.5, alarm=1.0):
    """The summary's timings and k_hat RMS, from the whole arrays (scenario.Summary's rules)."""

    def first(mask):
        idx = np.flatnonzero(mask)
        return float(time[idx[0]]) if idx.size else None

    start = 0.0 if onset is None else onset
    p_zero = first((time >= start) & (p <= 0.0))
    alt = first(np.abs(x[:, 3] - h_ref) > alarm)
    rms = None
    if onset is not None:
        end = p_zero if p_zero is not None and p_zero > onset + settle else time[-1]
        sel = (time >= onset + settle) & (time <= end)
        if sel.any():
            rms = np.sqrt(np.mean((k_hat[sel] - k[sel]) ** 2, axis=0))
    return p_zero, alt, rms


@pytest.mark.parametrize(
    "faults",
    [
        [{"rotor": 1, "step": {"at": 1.0, "to": 0.7}}],  # P never reaches 0
        [{"rotor": 2, "ramp": {"start": 0.5, "rate": 0.15, "floor": 0.0}}],  # P = 0 mid-run
        [{"rotor": 1, "step": {"at": 0.5, "to": 0.5}}],  # P = 0 within the settling time
        [],
    ],
)
def test_streamed_file_and_summary_equal_the_run_in_memory(paper, tmp_path, monkeypatch, faults):
    config = paper(sim={"duration": 4.0, "initial_state": HOVER}, faults=faults)
    monkeypatch.setattr(scenario, "CHUNK_STEPS", 333)  # many stretches, boundaries anywhere
    streamed = simulate(config, seed=11, output=tmp_path / "s.h5")
    assert streamed.result is None
    held = simulate(config, seed=11)
    write_results(held, tmp_path / "m.h5")
    with h5py.File(tmp_path / "s.h5") as s, h5py.File(tmp_path / "m.h5") as m:
        names = []
        s.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert "truth/x" in names and "time" in names
        for n in names:
            np.testing.assert_array_equal(s[n][()], m[n][()], err_msg=n)
        assert s["truth/x"].maxshape == (None, 8)  # chunked, growing along time
    r = held.result
    p_zero, alt, rms = _reference_summary(
        np.asarray(r.time),
        np.asarray(r.x),
        np.asarray(r.k),
        np.asarray(r.k_hat),
        np.asarray(r.capability),
        config.onset,
        config.controller.h_ref,
    )
    for summary in (streamed.summary, held.summary):
        assert summary["p_zero_time"] == p_zero and summary["altitude_error_time"] == alt
        if rms is None:
            assert summary["k_hat_rms"] is None
        else:
            np.testing.assert_allclose(summary["k_hat_rms"], rms, rtol=1e-12)
    rms_s, rms_h = streamed.summary.pop("k_hat_rms"), held.summary.pop("k_hat_rms")
    assert streamed.summary == held.summary
    assert (rms_s is None) == (rms_h is None)
    if rms_s is not None:
        np.testing.assert_allclose(rms_s, rms_h, rtol=1e-12)


PEAK = """
import resource, sys
from quadcap import scenario
from quadcap.config import parse_config
config = parse_config({"airframe": {"preset": "paper"}, "assessment": {"epsilon": 0.4},
                       "sim": {"duration": float(sys.argv[1]),
                               "initial_state": {"phi": 0.0, "theta": 0.0, "h": 10.0}}})
scenario.simulate(config, seed=1, output=sys.argv[2])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


@pytest.mark.slow  # 1,500 s of flight in two processes
def test_memory_does_not_grow_with_the_duration(tmp_path):
    """300 s and 1,200 s of the paper quadrotor: held in memory, the longer run would need
    about 350 MB more (0.39 kB a step); streamed, its peak is within a quarter of that."""

    def peak_kib(seconds):
        out = tmp_path / f"{seconds}.h5"
        done = subprocess.run(
            [sys.executable, "-c", PEAK, str(seconds), str(out)],
            capture_output=True,
            text=True,
            check=True,
        )
        with h5py.File(out) as f:
            assert len(f["time"]) == seconds * 1000
        return int(done.stdout.split()[-1])

    short, long = peak_kib(300), peak_kib(1200)
    held = 900_000 * 0.39  # KiB the 900 s more would take in memory
    assert long - short < 0.25 * held, (short, long)


def test_a_file_larger_than_the_free_space_is_refused_first(tmp_path, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda _: usage(10**9, 10**9 - 10**6, 10**6))
    out = tmp_path / "r.h5"
    result = CliRunner().invoke(main, ["simulate", "paper", "-o", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "sim.duration: 10,000 steps need about" in lines[0]
    assert list(tmp_path.iterdir()) == []


def _check_envelope(whole, env):
    """Per span of ceil(n / E) rows, the kept rows hold the minimum and maximum of every column
    of every series and of the estimate's errors (brute force over the whole arrays)."""
    from quadcap.formats import simulation as fmt

    n, span = whole.time.size, -(-whole.time.size // 70)
    rows = np.searchsorted(whole.time, env.time)
    np.testing.assert_array_equal(whole.time[rows], env.time)  # rows of the file, in order
    assert rows[0] == 0 and rows[-1] == n - 1
    series = {k: v.reshape(n, -1) for k, v in whole.arrays.items()}
    series["x error"] = whole.arrays[fmt.ESTIMATE_X] - whole.arrays[fmt.TRUTH_X]
    series["k error"] = whole.arrays[fmt.ESTIMATE_K] - whole.arrays[fmt.TRUTH_K]
    for name, values in series.items():
        for a in range(0, n, span):
            inside = rows[(rows >= a) & (rows < a + span)]
            for j in range(values.shape[1]):
                block, kept = values[a : a + span, j], values[inside, j]
                if np.isnan(block).any():  # a gap starts here: its first row is kept
                    assert np.isnan(kept).any(), (name, a, j)
                if np.isnan(block).all():
                    continue
                assert np.nanmax(kept) == np.nanmax(block), (name, a, j)
                assert np.nanmin(kept) == np.nanmin(block), (name, a, j)
    for key, values in env.arrays.items():
        np.testing.assert_array_equal(values, whole.arrays[key][rows], err_msg=key)


def test_an_envelope_keeps_every_extreme_of_every_span(paper, tmp_path, monkeypatch):
    """formats.simulation.read(envelope=E) of a simulated run, a block at a time."""
    from quadcap.formats import simulation as fmt

    config = paper(
        sim={"duration": 8.0, "initial_state": HOVER},
        faults=[{"rotor": 3, "ramp": {"start": 1.0, "rate": 0.2, "floor": 0.5}}],
    )
    out = tmp_path / "r.h5"
    simulate(config, seed=5, output=out)
    whole = fmt.read(out)
    assert fmt.read(out, envelope=4000).time.size == whole.time.size  # short: every row
    monkeypatch.setattr(fmt, "BLOCK_ROWS", 1000)  # several blocks of whole spans
    env = fmt.read(out, envelope=70)
    _check_envelope(whole, env)
    assert env.time.size < whole.time.size / 2


def test_an_envelope_keeps_the_gaps(tmp_path):
    """Series with NaN gaps (an exact margin that could not be evaluated): the envelope keeps a
    row of each gap and the extremes of the values around it."""
    from types import SimpleNamespace

    from quadcap.formats import simulation as fmt

    rng = np.random.default_rng(1)
    n, m = 5003, 4
    cols = {"x": 8, "k": m, "x_hat": 8, "d_hat": 4, "k_hat": m, "f_c": m}
    result = SimpleNamespace(time=np.arange(n) * 1e-3)
    for name, c in cols.items():
        setattr(result, name, rng.normal(size=(n, c)))
    for name in ("capability", "rho_fit", "rho_exact", "rho_true"):
        setattr(result, name, rng.normal(size=n))
    result.rho_exact[1000:1400] = np.nan  # a long gap, spanning spans
    result.rho_exact[3001] = np.nan  # a one-row gap
    result.k_hat[4000:, 2] = np.nan  # to the end
    out = tmp_path / "gaps.h5"
    with fmt.create(
        out, rotors=m, steps=n, assessment={}, rho_units="1", config_text="", seed=0
    ) as writer:
        writer.append(result)
        writer.finish({})
    _check_envelope(fmt.read(out), fmt.read(out, envelope=70))
