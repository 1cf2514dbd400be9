"""The assessment scenario: config schema, fault tracking, the paper scenario, results files,
crash handling and the `simulate` / `plot` commands."""

from __future__ import annotations

import json
import time

import h5py
import numpy as np
import pytest
import reference as ref
from click.testing import CliRunner
from quadcap import _core
from quadcap.cli import main
from quadcap.config import Fault, load_config, parse_config
from quadcap.scenario import plan, simulate, write_results
from quadcap.schema import ConfigError, packaged_config
from quadcap.variants import FAULT_SHAPES

# ---------------------------------------------------------------- schema


@pytest.mark.parametrize(
    ("faults", "message"),
    [
        ([{"rotor": 5, "step": {"at": 1.0, "to": 0.5}}], r"faults\[0\]\.rotor: no such rotor"),
        (
            [{"rotor": 0, "step": {"at": 1.0, "to": 0.5}}],
            r"faults\[0\]\.rotor: expected a number >= 1",
        ),
        ([{"rotor": 1.5, "step": {"at": 1.0, "to": 0.5}}], r"faults\[0\]\.rotor: expected a whole"),
        ([{"rotor": 1, "step": {"at": 1.0, "to": 1.2}}], r"faults\[0\]\.step\.to: .*<= 1"),
        ([{"rotor": 1, "step": {"at": 1.0, "to": -0.1}}], r"faults\[0\]\.step\.to: .*>= 0"),
        ([{"rotor": 1, "ramp": {"start": 1.0, "rate": 0.1, "floor": 2}}], r"ramp\.floor"),
        ([{"rotor": 1, "ramp": {"start": 1.0, "rate": 0.0}}], r"ramp\.rate: expected a number > 0"),
        ([{"rotor": 1, "points": [[0, 1], [1, 1.5]]}], r"points\[1\]\[1\]: .*<= 1"),
        ([{"rotor": 1, "points": [[2, 1], [1, 0.5]]}], r"points\[1\]\[0\]: times must not"),
        ([{"rotor": 1, "points": [[2, 1, 3]]}], r"points\[0\]: expected a pair"),
        (
            [{"rotor": 1, "step": {"at": 1, "to": 0.5}, "ramp": {"start": 1, "rate": 0.1}}],
            r"faults\[0\]: expected exactly one schedule of step, ramp, .*, got step, ramp$",
        ),
        ([{"rotor": 1}], r"faults\[0\]: expected exactly one schedule .* got none"),
        ([{"rotor": 1, "stepp": {"at": 1}}], r"faults\[0\]\.stepp: unknown key"),
        (
            [{"rotor": 1, "step": {"at": 1, "to": 0.5}}, {"rotor": 1, "step": {"at": 2, "to": 0}}],
            r"faults\[1\]\.rotor: rotor 1 already has a fault",
        ),
        ([{"rotor": 1, "step": {"at": 1, "to": 0.5, "by": 2}}], r"faults\[0\]\.step\.by: unknown"),
    ],
)
def test_bad_faults_name_the_key(paper, faults, message):
    with pytest.raises(ConfigError, match=message):
        paper(faults=faults)


@pytest.mark.parametrize(
    ("sim", "message"),
    [
        ({"dt": 0.0}, r"sim\.dt: expected a number > 0"),
        ({"dt": -0.001}, r"sim\.dt: expected a number > 0"),
        ({"duration": 0}, r"sim\.duration: expected a number > 0"),
        ({"duration": -1.0}, r"sim\.duration: expected a number > 0"),
        ({"duration": 0.0005}, r"sim\.duration: expected at least one step"),
        ({"seed": -1}, r"sim\.seed: expected a number >= 0"),
        ({"seed": "abc"}, r"sim\.seed: expected a number"),
        ({"initial_state": {"phi": 0.1, "x": 2}}, r"sim\.initial_state\.x: unknown key"),
    ],
)
def test_bad_sim_values_name_the_key(paper, sim, message):
    with pytest.raises(ConfigError, match=message):
        paper(sim=sim)


def test_other_bad_sections(paper):
    with pytest.raises(ConfigError, match=r"estimator\.R: expected a number or a list of 8"):
        paper(estimator={"R": [0.1, 0.2]})
    with pytest.raises(ConfigError, match=r"estimator\.tuning: expected one of spectral"):
        paper(estimator={"tuning": "continuous"})
    with pytest.raises(ConfigError, match=r"rho_fit\.coefficients: expected a list of 4 numbers"):
        paper(assessment={"rho_fit": {"family": "double_exponential", "coefficients": [1, 2]}})
    with pytest.raises(ConfigError, match=r"assessment\.epsilon: expected a number > 0"):
        paper(assessment={"epsilon": 0})
    with pytest.raises(ConfigError, match=r"controller\.gains\.roll: expected a list of 2"):
        paper(controller={"gains": {"thrust": [1, 1], "roll": [1], "pitch": [1, 1], "yaw": [1, 1]}})
    with pytest.raises(ConfigError, match=r"airframe: missing"):
        parse_config({k: v for k, v in _paper_data().items() if k != "airframe"})


def _paper_data():
    from quadcap.schema import read_yaml

    return read_yaml(packaged_config("paper.yaml"))


def test_airframe_and_faults_are_a_complete_scenario(write_yaml, tmp_path):
    """Every other section takes its documented default (the paper's table 3 values)."""
    data = {
        "airframe": {"preset": "paper"},
        "faults": [{"rotor": 2, "step": {"at": 1, "to": 0.7}}],
        "sim": {"duration": 2.0},
    }
    config = load_config(write_yaml(data))
    assert config.sim.dt == 0.001 and tuple(config.controller.gains[0]) == (10.0, 8.0)
    np.testing.assert_allclose(config.estimator.r_d, [0.4, 0.01568, 0.01568, 0.4])
    assert config.assessment.measure == "recovery" and config.assessment.steps == 8
    out = tmp_path / "s.h5"
    result = CliRunner().invoke(main, ["simulate", str(write_yaml(data)), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "measured (10000 trials, seed 2014)" in result.output
    with h5py.File(out) as f:
        assert f["assessment"].attrs["fit_family"] == "multilinear"


def k_of(fault: Fault, t) -> np.ndarray:
    return ref.health_at(fault.times, fault.health, t)


def test_schedules_as_knots():
    step = Fault(1, (1.0, 1.0), (1.0, 0.5))
    assert k_of(step, [0.0, 0.999, 1.0, 5.0]).tolist() == [1.0, 1.0, 0.5, 0.5]
    held = Fault(1, (1.0, 2.0), (0.8, 0.4))  # held outside the knots
    np.testing.assert_allclose(k_of(held, [0.0, 1.5, 3.0]), [0.8, 0.6, 0.4])
    for f in (step, held):
        c = _core.HealthSchedule(list(f.times), list(f.health))
        for t in (0.0, 0.5, 1.0, 1.25, 2.0, 9.0):
            assert c.at(t) == pytest.approx(float(k_of(f, t)), abs=1e-15)


# Each fault shape: (its schedule in a config, its k(t) by hand, its onset s).
HAND_SCHEDULES = {
    "step": ({"at": 2.0, "to": 0.3}, lambda t: np.where(t < 2.0, 1.0, 0.3), 2.0),
    "ramp": (
        {"start": 1.0, "rate": 0.2, "floor": 0.5},
        lambda t: np.clip(1.0 - 0.2 * (t - 1.0), 0.5, 1.0),
        1.0,
    ),
    "points": (  # the repeated time 1.5 is a jump from 0.6 to 0.4
        [[0.5, 1.0], [1.5, 0.6], [1.5, 0.4], [2.5, 0.9]],
        lambda t: np.where(
            t < 1.5, np.interp(t, [0.5, 1.5], [1.0, 0.6]), np.interp(t, [1.5, 2.5], [0.4, 0.9])
        ),
        0.5,
    ),
}


@pytest.mark.parametrize("shape", sorted(HAND_SCHEDULES))
def test_each_fault_shape_becomes_knots(paper, shape):
    """Each shape of variants.FAULT_SHAPES against its k(t) written out by hand, through the
    knots it hands the C++ HealthSchedule (a new shape needs its line in HAND_SCHEDULES)."""
    assert set(HAND_SCHEDULES) == set(FAULT_SHAPES)
    schedule, hand, onset = HAND_SCHEDULES[shape]
    s = paper(faults=[{"rotor": 2, shape: schedule}])
    (fault,) = s.faults
    t = np.array([0.0, 0.5, 1.0, 1.49, 1.5, 1.99, 2.0, 2.5, 3.5, 9.0])
    np.testing.assert_allclose(k_of(fault, t), hand(t), atol=1e-15)
    c = _core.HealthSchedule(list(fault.times), list(fault.health))
    np.testing.assert_allclose([c.at(x) for x in t], hand(t), atol=1e-15)
    assert fault.onset == onset == s.onset


# ---------------------------------------------------------------- tracking


HOVER = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "h": 10.0}


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
@pytest.mark.parametrize(
    "schedule",
    [{"step": {"at": 0.5, "to": 0.8}}, {"ramp": {"start": 0.5, "rate": 0.1, "floor": 0.75}}],
    ids=["step", "ramp"],
)
def test_rotor_health_converges(paper, rotor, schedule):
    config = paper(
        sim={"duration": 3.5, "initial_state": HOVER}, faults=[{"rotor": rotor, **schedule}]
    )
    r = simulate(config, seed=rotor).result
    late = np.asarray(r.time) >= 3.0
    err = np.abs(np.asarray(r.k_hat)[late] - np.asarray(r.k)[late]).mean(axis=0)
    assert np.all(err < 0.03), err


# ---------------------------------------------------------------- the paper scenario


@pytest.fixture(scope="module")
def paper_run():
    return simulate(load_config(packaged_config("paper.yaml")))


def test_paper_hover_holds_before_onset(paper_run):
    r, c = paper_run.result, paper_run.config
    t, x = np.asarray(r.time), np.asarray(r.x)
    before = (t >= 0.8) & (t < c.onset)
    assert np.abs(x[before, :2]).max() < 0.1  # attitude back near level from 0.5 rad
    assert np.abs(x[before, 3] - c.controller.h_ref).max() < 0.1
    assert np.abs(x[before, 2] - c.controller.psi_ref).max() < 0.05


def test_paper_p_reaches_zero_before_altitude_error(paper_run):
    s = paper_run.summary
    assert s["fault_onset"] == 1.0
    assert s["p_zero_time"] is not None and s["altitude_error_time"] is not None
    assert s["fault_onset"] < s["p_zero_time"] < s["altitude_error_time"]
    assert s["lead_time"] > 0.5
    p = np.asarray(paper_run.result.capability)
    t = np.asarray(paper_run.result.time)
    assert p[(t > 1.0) & (t < 1.2)].mean() > 0.5  # capability present right after the onset


def test_paper_k_hat_accuracy_target(paper_run):
    """k_hat_2, k_hat_3 RMS error from onset + 0.5 s to the time P reaches 0: <= 0.03."""
    rms = paper_run.summary["k_hat_rms"]
    assert rms[1] <= 0.03 and rms[2] <= 0.03, rms


def test_paper_literal_tuning_lags():
    run = simulate(load_config(packaged_config("paper-literal.yaml")))
    r = run.result
    t = np.asarray(r.time)
    sel = (t > 2.0) & (t < 4.0)
    lag = (np.asarray(r.k_hat)[sel] - np.asarray(r.k)[sel]).mean(axis=0)
    assert lag[1] > 0.05 and lag[2] > 0.05  # k_hat too high: it trails the ramp


# ---------------------------------------------------------------- results files


def _contents(path):
    out = {}
    with h5py.File(path) as f:
        out["attrs"] = {k: v for k, v in f.attrs.items() if k != "created"}

        def visit(name, obj):  # dimension-scale links hold per-file object references
            attrs = {
                k: np.asarray(v).tolist()
                for k, v in obj.attrs.items()
                if k not in ("DIMENSION_LIST", "REFERENCE_LIST")
            }
            if isinstance(obj, h5py.Dataset):
                data = obj[()]
                out[name] = (data.tolist() if data.dtype.kind == "O" else data.tobytes(), attrs)
            else:
                out[name] = attrs

        f.visititems(visit)
    return out


def test_same_seed_same_file(tmp_path, paper):
    config = paper(sim={"duration": 2.0})
    for name, seed in (("a.h5", 7), ("b.h5", 7), ("c.h5", 8)):
        write_results(simulate(config, seed), tmp_path / name)
    a, b, c = (_contents(tmp_path / n) for n in ("a.h5", "b.h5", "c.h5"))
    assert a.keys() == b.keys() and all(
        a[k] == b[k] if k != "attrs" else _same_attrs(a[k], b[k]) for k in a
    )
    assert a["estimate/x"] != c["estimate/x"]


def _same_attrs(x, y):
    return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)


def test_results_file_layout(tmp_path, paper):
    config = paper(sim={"duration": 1.0})
    run = simulate(config, seed=5)
    write_results(run, tmp_path / "r.h5")
    with h5py.File(tmp_path / "r.h5") as f:
        n = len(f["time"])
        assert n == 1000
        for name, cols in (
            ("truth/x", 8),
            ("truth/k", 4),
            ("estimate/x", 8),
            ("estimate/d", 4),
            ("estimate/k", 4),
            ("command/f", 4),
        ):
            assert f[name].shape == (n, cols), name
            assert f[name].attrs["units"]
        for name in (
            "assessment/P",
            "assessment/rho_hat_fit",
            "assessment/rho_hat_exact",
            "assessment/rho_true",
            "time",
        ):
            assert f[name].shape == (n,) and f[name].attrs["units"]
        assert f.attrs["seed"] == 5
        assert "quadcap_version" in f.attrs
        assert parse_config(__import__("yaml").safe_load(f.attrs["config"])).faults
        assert f.attrs["kind"] == "simulation"
        assert f["truth/x"].dims[0][0].name == "/time" and f["truth/x"].dims[1][0].name == "/state"
        assert [s.decode() for s in f["state"][()]] == [
            "phi",
            "theta",
            "psi",
            "h",
            "p",
            "q",
            "r",
            "v_h",
        ]
        assert "crash_time" not in f.attrs


def test_crash_is_a_result_and_the_file_is_complete(tmp_path, paper):
    config = paper(
        sim={"duration": 8.0, "initial_state": HOVER},
        faults=[{"rotor": 1, "step": {"at": 0.5, "to": 0.0}}],
    )
    run = simulate(config, seed=1)
    crash = run.summary["crash_time"]
    assert crash is not None and 0.5 < crash < 8.0
    assert run.summary["crash_reason"] in ("attitude beyond limit", "ground")
    write_results(run, tmp_path / "crash.h5")
    with h5py.File(tmp_path / "crash.h5") as f:
        assert f.attrs["crash_time"] == crash
        n = len(f["time"])
        assert f["time"][-1] == pytest.approx(crash - 0.001)
        for name in ("truth/x", "estimate/x", "estimate/k", "assessment/P"):
            assert len(f[name]) == n and np.isfinite(f[name][()]).all()


# ---------------------------------------------------------------- command line


def test_simulate_default_writes_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the working directory is a fresh temporary one
    runner = CliRunner()
    result = runner.invoke(main, ["simulate"])
    assert result.exit_code == 0, result.output
    assert "seed 2014" in result.output and "P first reaches 0" in result.output
    assert "lead time" in result.output and "wrote" in result.output
    with h5py.File(tmp_path / "paper.h5") as f:
        assert f.attrs["seed"] == 2014
    plot = runner.invoke(main, ["plot", "paper.h5", "-o", "fig.png"])
    assert plot.exit_code == 0, plot.output
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_json_output_and_seed(tmp_path):
    out = tmp_path / "run.h5"
    result = CliRunner().invoke(main, ["simulate", "--json", "--seed", "42", "-o", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["seed"] == 42 and summary["output"] == str(out)
    assert set(summary) >= {
        "fault_onset",
        "p_zero_time",
        "altitude_error_time",
        "lead_time",
        "k_hat_rms",
        "crash_time",
    }
    with h5py.File(out) as f:
        assert f.attrs["seed"] == 42


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "missing.yaml"], "no such file"),
        (["simulate", "--seed", "-3"], "seed"),
        (["plot", "nothing.h5"], "nothing.h5"),
    ],
)
def test_cli_errors_are_one_line(args, message):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    assert message in result.output and len(result.output.strip().splitlines()) == 1


def test_cli_bad_fault_names_the_key(write_yaml):
    data = _paper_data()
    data["faults"] = [{"rotor": 7, "ramp": {"start": 1.0, "rate": 0.1}}]
    result = CliRunner().invoke(main, ["simulate", str(write_yaml(data))])
    assert result.exit_code == 2
    assert result.output.startswith("quadcap: error: faults[0].rotor: no such rotor")
    assert len(result.output.strip().splitlines()) == 1


def test_cli_refuses_a_table_too_large_before_any_work(write_yaml):
    data = {
        "airframe": {"preset": "hexa-pnpnpn"},
        "faults": [{"rotor": 1, "step": {"at": 1, "to": 0.7}}],
        "assessment": {"N": 40},
    }
    start = time.perf_counter()
    result = CliRunner().invoke(main, ["simulate", str(write_yaml(data))])
    assert time.perf_counter() - start < 5.0
    assert result.exit_code == 2
    assert result.output.startswith(
        "quadcap: error: assessment.N: 40 steps give a facet table of about"
    )
    assert len(result.output.strip().splitlines()) == 1


def test_plot_rejects_a_file_that_is_not_results(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = [1, 2]
    result = CliRunner().invoke(main, ["plot", str(path)])
    assert result.exit_code == 2 and "is not a quadcap simulation or replay file" in result.output


# ---------------------------------------------------------------- rho_hat from a fit-rho file


def _fit_file(
    path,
    measure="recovery",
    family="double_exponential",
    coefficients=(1.0, 0.5, 0.1, 0.2),
    horizon=0.8,
    steps=8,
):
    with h5py.File(path, "w") as f:
        f.attrs["kind"] = "fit"
        g = f.create_group("settings")
        g.attrs["measure"], g.attrs["horizon_s"], g.attrs["steps"] = measure, horizon, steps
        f.create_dataset(f"fits/{family}/coefficients", data=np.array(coefficients))


def test_rho_fit_from_a_fit_file(tmp_path, write_yaml):
    _fit_file(tmp_path / "fit.h5")
    data = _paper_data()
    data["assessment"]["rho_fit"] = {"file": "fit.h5", "family": "double_exponential"}
    config = load_config(write_yaml(data))  # relative to the config's directory
    np.testing.assert_array_equal(plan(config).fit.coefficients, [1.0, 0.5, 0.1, 0.2])
    run = simulate(config, seed=1)
    tau = np.prod(np.asarray(run.result.k_hat), axis=1)
    np.testing.assert_allclose(
        np.asarray(run.result.rho_fit), np.exp(0.5 * tau) + 0.1 * np.exp(0.2 * tau), rtol=1e-12
    )


@pytest.mark.parametrize(
    ("kwargs", "rho_fit", "message"),
    [
        ({"measure": "acai"}, {"family": "double_exponential"}, "fits the acai measure"),
        ({}, {"family": "quadratic"}, "has no fits/quadratic/coefficients"),
        ({"coefficients": (np.nan, 1, 1, 1)}, {"family": "double_exponential"}, "failed"),
        ({"horizon": 1.0}, {"family": "double_exponential"}, "fitted for T = 1.0, N = 8"),
    ],
)
def test_bad_fit_files(tmp_path, write_yaml, kwargs, rho_fit, message):
    _fit_file(tmp_path / "fit.h5", **kwargs)
    data = _paper_data()
    data["assessment"]["rho_fit"] = {"file": "fit.h5", **rho_fit}
    with pytest.raises(ConfigError, match=r"assessment\.rho_fit\.file: .*" + message):
        plan(load_config(write_yaml(data)))


def test_missing_fit_file(write_yaml):
    data = _paper_data()
    data["assessment"]["rho_fit"] = {"file": "nowhere.h5", "family": "quadratic"}
    with pytest.raises(ConfigError, match=r"assessment\.rho_fit\.file: .*nowhere.h5: no such"):
        plan(load_config(write_yaml(data)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper.yaml", "paper-literal.yaml"])
def test_accuracy_over_seeds(name):
    """The accuracy target over ten seeds (paper.yaml); paper-literal is reported, not held."""
    config = load_config(packaged_config(name))
    rms = np.array([simulate(config, seed).summary["k_hat_rms"][1:3] for seed in range(10)])
    summaries = [simulate(config, seed).summary for seed in range(10)]
    assert all(s["p_zero_time"] < s["altitude_error_time"] for s in summaries)
    if name == "paper.yaml":
        assert rms.max() <= 0.03, rms
    else:
        assert rms.min() > 0.05, rms


def _multilinear_file(path, grid, values):
    with h5py.File(path, "w") as f:
        f.attrs["kind"] = "fit"
        g = f.create_group("settings")
        g.attrs["measure"], g.attrs["horizon_s"], g.attrs["steps"] = "recovery", 0.8, 8
        f.create_dataset("fits/multilinear/coefficients", data=values)
        f.create_dataset("fits/multilinear/grid", data=grid)


def test_multilinear_surrogate_from_a_fit_file(tmp_path, write_yaml):
    from scipy.interpolate import RegularGridInterpolator

    grid = np.linspace(0.6, 1.0, 3)
    values = np.random.default_rng(0).uniform(0, 1, (3, 3, 3, 3))
    _multilinear_file(tmp_path / "ml.h5", grid, values)
    data = _paper_data()
    data["sim"]["duration"] = 2.0
    data["assessment"]["rho_fit"] = {"file": "ml.h5", "family": "multilinear"}
    config = load_config(write_yaml(data))
    r = simulate(config, seed=2).result
    interp = RegularGridInterpolator((grid,) * 4, values, bounds_error=False, fill_value=None)
    np.testing.assert_allclose(np.asarray(r.rho_fit), interp(np.asarray(r.k_hat)), atol=1e-12)
    fit = _core.RhoFit()
    fit.family, fit.grid, fit.values = _core.FitFamily.multilinear, list(grid), list(values.ravel())
    for k in ([0.5, 1.1, 0.7, 0.95], [0.2, 0.6, 1.0, 0.61]):  # outside the grid: extrapolated
        assert fit.at(np.array(k)) == pytest.approx(float(interp([k])[0]), abs=1e-12)


def test_multilinear_needs_a_file_and_the_right_shape(tmp_path, write_yaml):
    data = _paper_data()
    data["assessment"]["rho_fit"] = {"family": "multilinear", "coefficients": [1]}
    with pytest.raises(ConfigError, match=r"rho_fit\.family: multilinear comes only from"):
        load_config(write_yaml(data))
    _multilinear_file(tmp_path / "ml.h5", np.linspace(0.6, 1, 3), np.zeros((3, 3, 3)))
    data["assessment"]["rho_fit"] = {"file": "ml.h5", "family": "multilinear"}
    with pytest.raises(
        ConfigError, match=r"rho_fit\.file: .* shape \(3, 3, 3\), the airframe has 4"
    ):
        plan(load_config(write_yaml(data)))


def test_rms_window_falls_back_to_the_end_when_p_drops_at_once(paper):
    config = paper(
        sim={"duration": 3.0, "initial_state": HOVER},
        faults=[{"rotor": 1, "step": {"at": 0.5, "to": 0.5}}],
    )
    s = simulate(config, seed=1).summary
    assert s["p_zero_time"] is not None and s["p_zero_time"] < 1.0
    assert s["k_hat_rms_window"][0] == 1.0 and s["k_hat_rms"] is not None
