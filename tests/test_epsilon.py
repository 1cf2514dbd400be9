"""The controller coefficient epsilon: the trial against its NumPy reference, the random streams,
reproducibility across threads, chunks and a Dask cluster, the Wilson interval, the LQR gain,
configs (controller type, epsilon from a file) and the `epsilon` command's error paths."""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import math
import re
import time

import h5py
import numpy as np
import pytest
import reference_epsilon as ref
import scipy.linalg
from click.testing import CliRunner
from conftest import loopback_cluster
from hypothesis import given, settings
from hypothesis import strategies as st
from quadcap import _core
from quadcap.cli import main
from quadcap.config import load_config, parse_config
from quadcap.controller import default_lqr_weights, lqr_gain
from quadcap.epsilon import (
    chunk_bounds,
    measure_epsilon,
    run_chunk,
    trial_problem,
    wilson_interval,
    write_epsilon,
)
from quadcap.formats.epsilon import read_result
from quadcap.scenario import plan, simulate
from quadcap.schema import ConfigError
from strategies import airframe_configs

HAVE_DASK = importlib.util.find_spec("distributed") is not None
RHO = 0.9994  # rho_T (T = 0.8 s, N = 8) of the paper quadrotor, to skip recomputing it


@pytest.fixture(scope="module")
def paper_cfg(paper_data):
    return parse_config(copy.deepcopy(paper_data))


def problem(cfg, controller="pd", **kwargs):
    return trial_problem(cfg, controller=controller, rho=kwargs.pop("rho", RHO), **kwargs)[0]


# ---------------------------------------------------------------- random streams


def test_initial_errors_match_the_reference_stream():
    for seed, trial in [(0, 0), (1, 0), (1, 1), (2014, 123456), (2**63 - 1, 2**40)]:
        got = np.asarray(_core.initial_error(seed, trial, 0.7))
        np.testing.assert_allclose(got, ref.initial_error(seed, trial, 0.7), rtol=1e-14, atol=0)


def test_initial_errors_are_uniform_in_norm_and_direction(paper_cfg):
    p = dataclasses.replace(problem(paper_cfg), horizon=0.001)  # one step: only the draws
    e0 = run_chunk(p, 5, 0, 20_000, threads=0).initial_error
    norm = np.linalg.norm(e0, axis=1)
    assert norm.max() <= RHO
    # norm uniform in [0, rho]: mean rho/2, variance rho^2/12 (4-sigma bounds)
    assert abs(norm.mean() - RHO / 2) < 4 * RHO / math.sqrt(12 * 20_000)
    direction = e0 / norm[:, None]
    assert np.abs(direction.mean(axis=0)).max() < 4 / math.sqrt(8 * 20_000)
    np.testing.assert_allclose(np.cov(direction.T), np.eye(8) / 8, atol=0.006)


# ---------------------------------------------------------------- the trial


@pytest.mark.parametrize("controller", ["pd", "lqr"])
def test_trial_matches_the_numpy_reference(paper_cfg, controller):
    p = problem(paper_cfg, controller)
    batch = run_chunk(p, 11, 40, 6, threads=2)
    for i in range(6):
        np.testing.assert_allclose(
            batch.initial_error[i], ref.initial_error(11, 40 + i, RHO), rtol=1e-14
        )
        e, crashed = ref.trial(p, batch.initial_error[i])
        np.testing.assert_allclose(batch.final_error[i], e, atol=1e-9)
        assert batch.crashed[i] == crashed
        assert batch.success[i] == (not crashed and np.linalg.norm(e) <= 0.1 * RHO)


@settings(max_examples=8, deadline=None)
@given(
    airframe_configs((4, 6, 8)),
    st.sampled_from(["pd", "lqr"]),
    st.floats(0.05, 1.5),
    st.integers(0, 2**63 - 1),
)
def test_trial_matches_the_reference_on_random_airframes(paper_data, frame, controller, rho, seed):
    data = copy.deepcopy(paper_data)
    data["airframe"] = frame
    data["assessment"]["epsilon_trials"] = {"rho": rho, "horizon": 0.15}
    p = trial_problem(parse_config(data), controller=controller)[0]
    batch = run_chunk(p, seed, 7, 3, threads=2)
    for i in range(3):
        e, crashed = ref.trial(p, batch.initial_error[i])
        np.testing.assert_allclose(batch.final_error[i], e, atol=1e-9)
        assert batch.crashed[i] == crashed


def test_a_large_error_crashes_and_fails(paper_cfg):
    p = problem(paper_cfg)
    out = _core.run_trial(p.spec(), np.array([1.3, 0, 0, 0, 25.0, 0, 0, 0]))
    assert out.crashed
    assert abs(out.final_error[0]) > p.attitude_limit


def test_the_origin_is_a_success(paper_cfg):
    out = _core.run_trial(problem(paper_cfg).spec(), np.zeros(8))
    assert not out.crashed
    assert np.linalg.norm(out.final_error) < 1e-9


# ---------------------------------------------------------------- reproducibility


def arrays(run):
    return {
        k: run.array(k)
        for k in ("initial_error", "final_error", "final_error_norm", "success", "crashed")
    }


def assert_same(a, b):
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_same_numbers_for_any_workers_and_chunks(paper_cfg):
    base = measure_epsilon(paper_cfg, 403, 7, workers=1, rho=RHO)
    for workers, chunk in [(2, None), (1, 50), (2, 7), (3, 400)]:
        other = measure_epsilon(paper_cfg, 403, 7, workers=workers, chunk=chunk, rho=RHO)
        assert_same(arrays(base), arrays(other))
        assert other.summary["epsilon"] == base.summary["epsilon"]
    # a chunk run on its own equals the same rows of the whole
    part = run_chunk(base.problem, 7, 100, 30)
    assert np.array_equal(part.final_error, base.array("final_error")[100:130])
    assert chunk_bounds(10, 4) == [(0, 4), (4, 4), (8, 2)]


def test_a_different_seed_gives_different_trials(paper_cfg):
    a = measure_epsilon(paper_cfg, 20, 1, rho=RHO)
    b = measure_epsilon(paper_cfg, 20, 2, rho=RHO)
    assert not np.array_equal(a.array("initial_error"), b.array("initial_error"))


def test_dask_local_cluster_gives_the_local_numbers(paper_cfg, local_cluster):
    local = measure_epsilon(paper_cfg, 300, 99, controller="lqr", rho=RHO)
    remote = measure_epsilon(
        paper_cfg, 300, 99, controller="lqr", rho=RHO, scheduler=local_cluster.scheduler_address
    )
    assert remote.summary["chunks"] > 1
    assert_same(arrays(local), arrays(remote))
    assert remote.summary["epsilon"] == local.summary["epsilon"]


# ---------------------------------------------------------------- Wilson interval


@pytest.mark.parametrize(
    ("successes", "trials", "low", "high"),
    # Newcombe, Statistics in Medicine 17 (1998) 857, table I, method 3 (Wilson score)
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_published_values(successes, trials, low, high):
    lo, hi = wilson_interval(successes, trials)
    assert lo == pytest.approx(low, abs=6e-5)
    assert hi == pytest.approx(high, abs=6e-5)


@pytest.mark.parametrize(("successes", "trials"), [(0, 1), (1, 1), (3, 10), (4047, 10_000)])
def test_wilson_interval_is_the_score_test_inversion(successes, trials):
    # the bounds are the roots in p of (p_hat - p)^2 = z^2 p (1 - p) / n
    z, n, p_hat = 1.959963984540054, trials, successes / trials
    roots = np.sort(np.roots([1 + z * z / n, -(2 * p_hat + z * z / n), p_hat * p_hat]).real)
    np.testing.assert_allclose(wilson_interval(successes, trials), roots, atol=1e-12)
    assert wilson_interval(successes, trials, 0.99)[0] <= roots[0]


def test_wilson_interval_rejects_bad_counts():
    for s, n in [(-1, 10), (11, 10), (0, 0)]:
        with pytest.raises(ValueError):
            wilson_interval(s, n)


# ---------------------------------------------------------------- LQR


def test_lqr_gain_solves_the_riccati_equation(paper_cfg):
    af = paper_cfg.airframe
    q, r = default_lqr_weights(af)
    k = lqr_gain(af, q, r)
    a, b = af.hover_linearisation()
    qm, rm = np.diag(q), np.diag(r)
    p = scipy.linalg.solve_continuous_are(a, b, qm, rm)
    np.testing.assert_allclose(k, np.linalg.solve(rm, b.T @ p), rtol=1e-12)
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(rm, b.T) @ p + qm
    assert np.abs(residual).max() < 1e-9 * max(1.0, np.abs(p).max())
    assert np.all(np.linalg.eigvals(a - b @ k).real < 0)
    # decoupled double integrators x'' = b v: the position gain is sqrt(q_x / r), the rate gain
    # sqrt(q_v / r + 2 k_x / b)
    k_phi = math.sqrt(q[0] / r[1])
    assert k[1, 0] == pytest.approx(k_phi, rel=1e-9)
    assert k[1, 4] == pytest.approx(math.sqrt(q[4] / r[1] + 2 * k_phi * af.inertia[0]), rel=1e-9)


def test_pd_and_lqr_both_run(paper_cfg):
    pd = measure_epsilon(paper_cfg, 200, 3, controller="pd", rho=RHO).summary
    lqr = measure_epsilon(paper_cfg, 200, 3, controller="lqr", rho=RHO).summary
    for s in (pd, lqr):
        assert 0.0 < s["epsilon"] < 1.0
        assert s["ci_low"] < s["epsilon"] < s["ci_high"]
    assert pd["controller"] == "pd" and lqr["controller"] == "lqr"
    assert pd["epsilon"] != lqr["epsilon"]


def test_lqr_scenario_config_runs(paper, paper_data):
    ctl = {**paper_data["controller"], "type": "lqr", "lqr": {"Q": 1.0, "R": [0.01, 1, 1, 0.01]}}
    cfg = paper(controller=ctl, sim={"duration": 0.5})
    assert cfg.controller.type == "lqr"
    np.testing.assert_allclose(cfg.controller.lqr.r, [0.01, 1, 1, 0.01])
    run = simulate(cfg, 1)
    assert run.summary["crash_time"] is None
    # an LQR scenario needs neither PD gains nor weights
    data = copy.deepcopy(paper_data)
    data["controller"] = {"type": "lqr", "reference": {"h": 10.0, "psi": "initial"}}
    lqr_only = parse_config(data)
    assert lqr_only.controller.lqr is None
    # the PD gains default to the paper's, so the LQR scenario can also be rated with them
    assert tuple(lqr_only.controller.gains[1]) == (5.0, 0.8)
    assert trial_problem(lqr_only, controller="pd", rho=RHO)[0].controller == "pd"
    assert simulate(lqr_only, 1).summary["duration"] > 0
    # the paper config spells out the default weights
    q, r = default_lqr_weights(lqr_only.airframe)
    np.testing.assert_allclose(paper().controller.lqr.q, q)
    np.testing.assert_allclose(paper().controller.lqr.r, r)
    # a PD scenario on an airframe without yaw authority does not need LQR weights
    data = copy.deepcopy(paper_data)
    data["airframe"]["rotor_defaults"]["k_mu"] = 0.0
    del data["controller"]["lqr"]
    assert parse_config(data).controller.lqr is None


@pytest.mark.parametrize(
    ("controller", "message"),
    [
        ({"type": "mpc"}, r"controller\.type: expected one of pd, lqr, got 'mpc'"),
        (
            {"type": "lqr", "lqr": {"R": [1, 1, 0, 1]}},
            r"controller\.lqr\.R\[2\]: expected a number > 0",
        ),
        (
            {"type": "lqr", "lqr": {"Q": [1, 1]}},
            r"controller\.lqr\.Q: expected a number or a list of 8",
        ),
        ({"type": "lqr", "lqr": {"S": 1}}, r"controller\.lqr\.S: unknown key"),
    ],
)
def test_bad_controller_config(paper, paper_data, controller, message):
    with pytest.raises(ConfigError, match=message):
        paper(controller={**paper_data["controller"], **controller})


# ---------------------------------------------------------------- settings and files


def test_rho_defaults_to_rho_t_of_the_healthy_airframe(paper_cfg):
    from quadcap import recovery

    p, source, _ = trial_problem(paper_cfg)
    assert p.rho == pytest.approx(recovery.airframe_recovery_degree(paper_cfg.airframe, 0.8, 8))
    assert p.rho == pytest.approx(RHO, abs=1e-4)
    assert "rho_T" in source
    assert p.tolerance == pytest.approx(0.1 * p.rho)
    assert p.horizon == 0.8 and p.dt == 0.001


def test_epsilon_trial_settings_from_the_config(paper, paper_data):
    asm = {
        **paper_data["assessment"],
        "epsilon_trials": {"rho": 0.5, "tolerance": 0.2, "horizon": 0.4},
    }
    p, source, _ = trial_problem(paper(assessment=asm))
    assert (p.rho, p.tolerance, p.horizon) == (0.5, pytest.approx(0.1), 0.4)
    assert "config" in source
    with pytest.raises(
        ConfigError, match=r"assessment\.epsilon_trials\.tolerance: expected a number > 0"
    ):
        paper(assessment={**asm, "epsilon_trials": {"tolerance": 0}})
    with pytest.raises(ConfigError, match=r"assessment\.epsilon_trials\.rho: expected a number"):
        paper(assessment={**asm, "epsilon_trials": {"rho": "big"}})


def test_results_file_and_epsilon_from_it(paper_cfg, paper_data, tmp_path):
    run = measure_epsilon(paper_cfg, 50, 4, rho=RHO)
    out = tmp_path / "eps.h5"
    write_epsilon(run, out, paper_cfg.text)
    with h5py.File(out) as f:
        assert f["initial_error"].shape == (50, 8)
        assert f["success"].dtype == np.uint8 and f["success"][()].sum() == run.summary["successes"]
        assert f["final_error_norm"].shape == (50,)
        assert f.attrs["seed"] == 4 and f.attrs["epsilon"] == run.summary["epsilon"]
        assert f["settings"].attrs["controller"] == "pd"
        assert f["settings"].attrs["rho"] == RHO
    info = read_result(out, "test")
    assert info["epsilon"] == run.summary["epsilon"] and info["trials"] == 50

    def config(controller="pd", **assessment):
        data = copy.deepcopy(paper_data)
        data["assessment"].pop("epsilon")
        data["assessment"].update(assessment)
        data["controller"]["type"] = controller
        return plan(parse_config(data))

    p = config(epsilon_file=str(out))
    assert p.epsilon == run.summary["epsilon"]
    assert p.epsilon_source == str(out)
    with pytest.raises(
        ConfigError,
        match=r"epsilon_file: .* measured the pd controller, the "
        "scenario uses lqr",
    ):
        config("lqr", epsilon_file=str(out))
    with pytest.raises(ConfigError, match=r"assessment: give epsilon or epsilon_file, not both"):
        config(epsilon=0.5, epsilon_file=str(out))
    assert config(epsilon_trials={"trials": 200, "rho": RHO}).epsilon_source.startswith(
        "measured (200 trials, seed 2014)"
    )
    with pytest.raises(ConfigError, match=r"epsilon_file: .*none.h5: no such file"):
        config(epsilon_file=str(tmp_path / "none.h5"))


# ---------------------------------------------------------------- the command


def test_cli_json_and_file(write_yaml, paper_data, tmp_path):
    path = write_yaml(paper_data)
    out = tmp_path / "e.h5"
    args = ["--trials", "40", "--seed", "12", "--rho", str(RHO), "--controller", "lqr"]
    res = CliRunner().invoke(main, ["epsilon", str(path), *args, "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    for key in ("epsilon", "ci_low", "ci_high", "trials", "seed"):
        assert key in data
    assert data["trials"] == 40 and data["seed"] == 12 and data["controller"] == "lqr"
    assert read_result(out, "test")["epsilon"] == data["epsilon"]


def test_cli_default_output_and_text(write_yaml, paper_data, tmp_path, monkeypatch):
    path = write_yaml(paper_data, "scen.yaml")
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, ["epsilon", str(path), "--trials", "10", "--rho", "0.5"])
    assert res.exit_code == 0, res.output
    assert "epsilon = " in res.output and "seed " in res.output
    assert (tmp_path / "scen-epsilon-pd.h5").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trials", "0"], "--trials"),
        (["--workers", "0"], "--workers"),
        (["--controller", "mpc"], "--controller"),
        (["--rho", "-1"], "--rho: expected a number > 0"),
        (["--tolerance", "0"], "tolerance: expected a number > 0"),
        (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers"),
        pytest.param(
            ["--scheduler", "nohost"],
            "--scheduler: not a scheduler address 'nohost'",
            marks=pytest.mark.skipif(not HAVE_DASK, reason="needs dask.distributed"),
        ),
        (["-o", "/nonexistent/dir/e.h5"], "-o/--output: folder /nonexistent/dir does not exist"),
    ],
)
def test_cli_bad_input(write_yaml, paper_data, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    path = write_yaml(paper_data)
    res = CliRunner().invoke(main, ["epsilon", str(path), "--trials", "5", *args])
    assert res.exit_code == 2
    assert message in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.h5*"))


def test_cli_unreachable_scheduler_fails_fast(write_yaml, paper_data, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.chdir(tmp_path)
    path = write_yaml(paper_data)
    start = time.perf_counter()
    res = CliRunner().invoke(
        main, ["epsilon", str(path), "--trials", "5", "--scheduler", "tcp://127.0.0.1:1"]
    )
    assert time.perf_counter() - start < 10
    assert res.exit_code == 2
    assert "--scheduler: cannot reach a Dask scheduler at 'tcp://127.0.0.1:1'" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.h5*"))


@pytest.mark.slow  # a cross-check of the Dask path against the local fit
def test_fit_rho_on_a_dask_cluster_gives_the_local_fit(write_yaml, paper_data, local_cluster):
    path = write_yaml({"airframe": paper_data["airframe"]})
    args = ["fit-rho", str(path), "--samples", "40", "--seed", "3", "--steps", "4", "--json"]
    local = CliRunner().invoke(main, args)
    assert local.exit_code == 0, local.output
    remote = CliRunner().invoke(main, [*args, "--scheduler", local_cluster.scheduler_address])
    assert remote.exit_code == 0, remote.output
    assert json.loads(remote.output)["fits"] == json.loads(local.output)["fits"]
    bad = CliRunner().invoke(main, [*args, "--scheduler", "tcp://127.0.0.1:1"])
    assert bad.exit_code == 2 and "--scheduler: cannot reach" in bad.output


def test_a_scheduler_without_workers_is_refused(paper_cfg):
    distributed = pytest.importorskip("distributed")
    from quadcap import cluster

    with loopback_cluster(distributed, workers=0) as empty:
        with pytest.raises(ConfigError, match=r"^scheduler: .* has no workers"):
            cluster.connect(empty.scheduler_address, timeout=0.5)
        with pytest.raises(ConfigError, match=r"has no workers"):
            measure_epsilon(
                paper_cfg, 5, 1, rho=RHO, scheduler=empty.scheduler_address, connect_timeout=0.5
            )


def test_cli_default_output_is_never_replaced(write_yaml, paper_data, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = write_yaml(paper_data, "scen.yaml")
    args = ["epsilon", str(path), "--trials", "10", "--rho", "0.5"]
    assert CliRunner().invoke(main, args).exit_code == 0
    before = (tmp_path / "scen-epsilon-pd.h5").stat().st_mtime_ns
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2 and "exists; pass --force" in res.output
    assert (tmp_path / "scen-epsilon-pd.h5").stat().st_mtime_ns == before
    assert CliRunner().invoke(main, [*args, "--force"]).exit_code == 0
    # an airframe alone is enough: the controller and the trials take their defaults
    path = write_yaml({"airframe": paper_data["airframe"]}, "bare.yaml")
    res = CliRunner().invoke(main, ["epsilon", str(path), "--trials", "5", "--rho", "0.5"])
    assert res.exit_code == 0, res.output


PACKAGED_EPSILONS = (
    "paper",
    "paper-literal",
    "hexa-scenario",
    "octo-scenario",
    "px4-quadx",
    "rflymad-hil",
)
_NOTE = re.compile(
    r"quadcap epsilon configs/(?P<name>[\w-]+)\.yaml --trials (?P<trials>\d+) --seed "
    r"(?P<seed>\d+)\s+# (?P<successes>\d+) of (?P=trials) trials[^:]*: 95% Wilson interval "
    r"\[(?P<low>[\d.]+), (?P<high>[\d.]+)\]"
)


def _epsilon_note(name):
    """The measurement noted beside a packaged config's epsilon: its command, its count and
    its interval."""
    from quadcap.schema import packaged_config

    text = packaged_config(name).read_text()
    match = _NOTE.search(text)
    assert match is not None and match["name"] == name, f"{name}: no epsilon note"
    return load_config(packaged_config(name)), match


@pytest.mark.parametrize("name", PACKAGED_EPSILONS)
def test_packaged_epsilons_are_precise_and_noted_with_their_interval(name):
    """Each packaged epsilon is the noted count over the noted trials, with the noted 95 %
    Wilson interval, whose half-width is at most 0.002."""
    cfg, note = _epsilon_note(name)
    trials, successes = int(note["trials"]), int(note["successes"])
    assert cfg.assessment.epsilon == round(successes / trials, 4)
    low, high = wilson_interval(successes, trials, 0.95)
    assert (round(low, 4), round(high, 4)) == (float(note["low"]), float(note["high"]))
    assert (high - low) / 2 <= 0.002
    assert low <= cfg.assessment.epsilon <= high


def test_packaged_epsilons_have_a_seed_per_airframe():
    seeds = {}
    for name in PACKAGED_EPSILONS:
        cfg, note = _epsilon_note(name)
        seeds.setdefault(int(note["seed"]), set()).add(cfg.airframe.name)
    assert all(len(airframes) == 1 for airframes in seeds.values())


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in PACKAGED_EPSILONS if n != "paper-literal"])
def test_packaged_epsilons_reproduce_their_measurement(name):
    """A fresh run of the noted command (about a minute each here) gives the noted count, so
    the packaged value and its interval are what quadcap measures (paper-literal shares
    paper's airframe, controller and seed)."""
    cfg, note = _epsilon_note(name)
    run = measure_epsilon(cfg, int(note["trials"]), int(note["seed"]))
    assert run.summary["successes"] == int(note["successes"])
    assert float(note["low"]) <= run.summary["epsilon"] <= float(note["high"])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "controller", "value"),
    [("paper.yaml", "lqr", 0.5275)],
)
def test_packaged_epsilons_reproduce(name, controller, value):
    from quadcap.schema import packaged_config

    cfg = load_config(packaged_config(name))
    run = measure_epsilon(cfg, 10_000, 2014, controller=controller)
    assert run.summary["epsilon"] == (cfg.assessment.epsilon if value is None else value)
