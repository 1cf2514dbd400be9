"""The fixed-interval smoother of log replay (cpp/include/quadcap/smoother.hpp), the standard
deviation of k_hat, innovations and the logged reference of P: the C++ `run_replay` against its
NumPy port (tests/reference_replay.py), and what smoothing buys on synthetic logs."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import quadcap
from quadcap import _core, flightlog, replay
from quadcap.config import parse_config
from quadcap.formats import replay as fmt
from quadcap.scenario import plan, simulate
from quadcap.schema import packaged_config, read_yaml
from reference_loop import Reference
from reference_replay import (
    BASELINE_FIELDS,
    KEYS,
    baseline_replay,
    replay_reference,
    write_result,
)
from synthetic_log import BOOT_OFFSET, LogPlan, write_log

CPP_FIELDS = dict(
    zip(
        KEYS,
        ("x_hat", "d_hat", "k_hat", "k_std", "capability", "rho_fit", "rho_exact", "x_error"),
        strict=True,
    )
)
SMOOTH_FIELDS = {  # the port's key: the ReplayResult field
    f"{key}_smooth": field.replace("_hat", "") + "_smooth" for key, field in CPP_FIELDS.items()
}


def quad_data(faults: list, duration: float) -> dict:
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = faults
    data["sim"]["duration"] = duration
    return data


def synthetic_flight(data: dict, seed: int, log_plan: LogPlan):
    config = parse_config(data)
    run = simulate(config, seed=seed)
    folder = Path(tempfile.mkdtemp(prefix="quadcap-smoother-"))
    ulg, _ = write_log(run, log_plan, folder)
    flight = flightlog.align(flightlog.read_ulog(ulg), config.log, config.airframe.f_max)
    return config, run, flight


def acai_data(faults: list, duration: float) -> dict:
    data = quad_data(faults, duration)
    data["assessment"] = {
        "measure": "acai",
        "rho_fit": {"family": "quadratic", "coefficients": [0.0, 2.0, -1.0]},
        "epsilon": 0.4,
    }
    return data


def close(a, b, rtol: float, name: str) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 1.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale, err_msg=name)


# ---------------------------------------------------------------- against the NumPy port


@pytest.fixture(scope="module")
def short_quad():
    data = acai_data([{"rotor": 1, "step": {"at": 0.5, "to": 0.6}}], duration=1.5)
    config, _, flight = synthetic_flight(data, 1, LogPlan(seed=1))
    af = config.airframe

    def acai(k):
        return quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point)

    return config, flight, acai


def test_smoother_matches_numpy_port(short_quad):
    """Causal and smoothed series, k_std and innovations agree with the NumPy port to 1e-9 of
    each series' scale on a short synthetic log with a step fault."""
    config, flight, acai = short_quad
    p = plan(config)
    result = _core.run_replay(replay.build_spec(p, flight.dt), flight.x, flight.f)
    ref = replay_reference(p, flight.x, flight.f, flight.dt, acai, smooth=True)
    assert np.min(ref["k_hat"]) < 0.8 and np.min(ref["k_hat_smooth"]) < 0.8
    for key, field in CPP_FIELDS.items():
        close(getattr(result, field), ref[key], 1e-9, field)
    for key, field in SMOOTH_FIELDS.items():
        close(getattr(result, field), ref[key], 1e-9, field)
    close(result.innovation, ref["innovation"], 1e-9, "innovation")
    close(result.innovation_variance, ref["innovation_variance"], 1e-9, "innovation_variance")
    assert np.isnan(result.innovation[0]).all() and np.isnan(result.k_std[0]).all()
    # Smoothing is a backward pass only: the causal series are those of a run without it.
    spec = replay.build_spec(p, flight.dt)
    spec.smooth = False
    causal = _core.run_replay(spec, flight.x, flight.f)
    for field in (*CPP_FIELDS.values(), "innovation", "innovation_variance"):
        np.testing.assert_array_equal(getattr(causal, field), getattr(result, field))
    assert causal.x_smooth.shape == (0, 8) and causal.k_smooth.shape == (0, 4)
    assert causal.capability_smooth.shape == (0,)


def test_walk_alone_matches_numpy_port(short_quad):
    """follow_commands off: d is the paper's random walk alone, against the port without the
    drift (on, the default, the test above: d also moves by B_f diag(1 - k_hat) (f_c,i -
    f_c,i-1) at each step; what that buys is in test_validation, the loss-r1 causal level)."""
    config, flight, acai = short_quad
    p = plan(config)
    spec = replay.build_spec(p, flight.dt)
    spec.follow_commands = False
    result = _core.run_replay(spec, flight.x, flight.f)
    ref = replay_reference(
        p, flight.x, flight.f, flight.dt, acai, smooth=True, follow_commands=False
    )
    assert not ref["drift"].any()
    for key, field in {**CPP_FIELDS, **SMOOTH_FIELDS}.items():
        close(getattr(result, field), ref[key], 1e-9, field)
    following = replay_reference(p, flight.x, flight.f, flight.dt, acai)
    assert np.abs(following["drift"]).max() > 1e-3  # the default moved d


def test_per_rotor_walk_matches_numpy_port(short_quad):
    """run_replay's `walk`: per-rotor factors on the fault walk, random in [1e-4, 1] and held
    in blocks, against the port's R_d^1/2 G diag(s) G^T R_d^1/2 (scipy's sqrtm for
    (B_f B_f^T)^-1/2); all factors 1 is the tuning's walk (to rounding: G G^T = I in exact
    arithmetic)."""
    config, flight, acai = short_quad
    p = plan(config)
    n, m = flight.f.shape
    rng = np.random.default_rng(8)
    walk = np.repeat(10.0 ** rng.uniform(-4, 0, (n // 25 + 1, m)), 25, axis=0)[:n]
    spec = replay.build_spec(p, flight.dt)
    result = _core.run_replay(spec, flight.x, flight.f, None, walk)
    ref = replay_reference(p, flight.x, flight.f, flight.dt, acai, smooth=True, walk=walk)
    for key, field in {**CPP_FIELDS, **SMOOTH_FIELDS}.items():
        close(getattr(result, field), ref[key], 1e-9, field)
    plain = _core.run_replay(spec, flight.x, flight.f)
    ones = _core.run_replay(spec, flight.x, flight.f, None, np.ones((n, m)))
    for field in (*CPP_FIELDS.values(), *SMOOTH_FIELDS.values()):
        close(getattr(ones, field), getattr(plain, field), 1e-12, field)
    with pytest.raises(ValueError, match="walk"):
        _core.run_replay(spec, flight.x, flight.f, None, np.ones((n, m + 1)))


def test_hexacopter_smoother_matches_numpy_port():
    """Six rotors: the bounded, tie-broken fit on the smoothed d, and k_std through
    (A^T A + w^2 I)^-1 A^T, against the port (bounded solves agree to 1e-7, as in
    test_replay)."""
    data = read_yaml(packaged_config("hexa-scenario"))
    quad = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = [{"rotor": 1, "step": {"at": 0.3, "to": 0.5}}]
    data["sim"]["duration"] = 0.8
    for key in ("R", "Q"):
        data["estimator"][key] = quad["estimator"][key]
    data["estimator"]["R_d"] = [6.0, 0.227, 0.227, 0.06]
    data["log"] = {"motors": [1, 2, 3, 4, 5, 6], "thrust": {"model": "thr_mdl_fac"}}
    kept = {k: v for k, v in data["assessment"].items() if k not in ("T", "N")}
    data["assessment"] = {**kept, "measure": "acai"}
    config, _, flight = synthetic_flight(
        data, 2, LogPlan(seed=4, commands="actuator_motors", f_max=6.125)
    )
    af = config.airframe

    def acai(k):
        return quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point)

    p = plan(config)
    result = _core.run_replay(replay.build_spec(p, flight.dt), flight.x, flight.f)
    ref = replay_reference(p, flight.x, flight.f, flight.dt, acai, smooth=True)
    for key, field in CPP_FIELDS.items():
        close(getattr(result, field), ref[key], 1e-7, field)
    for key, field in SMOOTH_FIELDS.items():
        close(getattr(result, field), ref[key], 1e-7, field)


# ---------------------------------------------------------------- what smoothing buys


def linear_gaussian(seed: int, steps: int = 1500, dt: float = 0.004):
    """A log from the filter's own model: the Euler step of the EKF with Gaussian process noise
    of exactly its Q on p, q, r, v_h, d a random walk of exactly its R_d from a 20 % loss on
    every rotor, measurements with exactly its R, commands from the PD controller on the truth
    (near hover: the linearisations are nearly exact). Returns the spec, measured, thrust,
    the true augmented states and the commands' u_c."""
    config = parse_config(quad_data([], 10.0))
    p = plan(config)
    ref = Reference(config.airframe, p)
    rng = np.random.default_rng(seed)
    q = np.array([1e-4, 1e-4, 1e-4, 1e-3]) * dt
    r_d = np.array([0.1, 0.005, 0.005, 5e-5]) * dt
    r = np.array([4e-6, 4e-6, 4e-6, 4e-4, 1e-4, 1e-4, 1e-4, 4e-4])
    x = np.zeros(8)
    x[3] = 10.0
    f_hover = np.full(4, config.airframe.mass * config.airframe.gravity / 4)
    d = ref.bf @ (0.2 * f_hover)
    truth, measured, thrust = [], [], []
    for _ in range(steps):
        f_c = ref.control(x)
        truth.append(np.concatenate([x, d]))
        measured.append(x + rng.normal(0, np.sqrt(r)))
        thrust.append(f_c)
        u = ref.bf @ f_c - d
        x = x + dt * ref_derivative(ref, x, u)
        x[4:] += rng.normal(0, np.sqrt(q))
        d = d + rng.normal(0, np.sqrt(r_d))
    spec = replay.build_spec(p, dt)
    tuning = _core.EkfTuning()
    tuning.process, tuning.fault, tuning.measurement = q, r_d, r
    tuning.initial = np.concatenate([r, np.full(4, 1e-2)])
    spec.assessment.ekf = tuning
    return spec, np.array(measured), np.array(thrust), np.array(truth), ref


def ref_derivative(ref: Reference, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    from reference_loop import derivative

    return derivative(x, u, ref.mass, ref.g, ref.inertia)


@pytest.fixture(scope="module")
def gaussian_log():
    spec, measured, thrust, truth, ref = linear_gaussian(seed=3)
    # The truth's d differs from d_hat = 0 at the start: let P0 say so.
    tuning = spec.assessment.ekf
    tuning.initial = np.concatenate([tuning.measurement, np.square(truth[0, 8:]) + 1e-2])
    return spec, measured, thrust, truth, ref, _core.run_replay(spec, measured, thrust)


def test_smoother_beats_the_filter_on_a_linear_gaussian_log(gaussian_log):
    """On the filter's own model the smoothed estimate's error is well below the filter's for
    every one of the twelve states (RMS over the log after the first 0.2 s)."""
    _, _, _, truth, _, result = gaussian_log
    keep = slice(50, None)
    causal = np.hstack([result.x_hat, result.d_hat])[keep] - truth[keep]
    smoothed = np.hstack([result.x_smooth, result.d_smooth])[keep] - truth[keep]
    rms_causal = np.sqrt(np.mean(causal**2, axis=0))
    rms_smoothed = np.sqrt(np.mean(smoothed**2, axis=0))
    # Measured (seed 3): smoothed / causal RMS 0.46 to 0.70 over the twelve states.
    assert np.all(rms_smoothed < 0.75 * rms_causal), (rms_smoothed / rms_causal).round(3)


def test_k_std_is_calibrated_on_a_linear_gaussian_log(gaussian_log):
    """k_std is the spread of k_hat about the truth when the filter's noise is the truth's:
    the normalised error (k_hat - k) / k_std has an RMS near 1 and about 95 % of it lies within
    2, for the causal and the smoothed estimate (k from 0.8, inside the bounds [0, 1])."""
    _, _, thrust, truth, ref, result = gaussian_log
    n = len(truth)
    f_c = thrust[np.maximum(np.arange(n) - 1, 0)]  # the command each row's k is fitted with
    k_true = 1 - np.linalg.solve(ref.bf, truth[:, 8:].T).T / f_c
    inside = np.all((k_true > 0.1) & (k_true < 0.95), axis=1)  # the bounds inactive
    inside[:100] = False
    assert inside.mean() > 0.8
    for k_hat, k_std in ((result.k_hat, result.k_std), (result.k_smooth, result.k_std_smooth)):
        z = ((k_hat - k_true) / k_std)[inside]
        # Measured (seed 3): RMS 0.97 causal, 1.00 smoothed; within 2: 96 %, 95 %.
        assert 0.8 < np.sqrt(np.mean(z**2)) < 1.2
        assert 0.9 < np.mean(np.abs(z) < 2) < 0.99
    assert np.all(np.median(result.k_std_smooth, axis=0) < np.median(result.k_std[1:], axis=0))


@pytest.fixture(scope="module")
def quad_step():
    """tests/test_replay.py's quad_step log: rotor 2 steps to 0.7 at 6 s, 14 s at 250 Hz."""
    data = quad_data([{"rotor": 2, "step": {"at": 6.0, "to": 0.7}}], 14.0)
    config, run, flight = synthetic_flight(data, 5, LogPlan(seed=2))
    result = _core.run_replay(replay.build_spec(plan(config), flight.dt), flight.x, flight.f)
    t = flight.time - BOOT_OFFSET
    t_sim = np.asarray(run.result.time)
    k = np.asarray(run.result.k)
    k_true = np.column_stack([np.interp(t, t_sim, k[:, j]) for j in range(k.shape[1])])
    return config, flight, result, t, k_true


def test_smoothed_k_on_a_step_fault_log(quad_step):
    """k RMS error against the truth from 1 s after take-off (the onset included). Measured
    with the packaged px4-quadx tuning in the tree at the time: causal [0.035 0.036 0.035
    0.035], smoothed [0.026 0.026 0.023 0.022] (0.62 to 0.73 of causal); rotor 2 in the second
    after the onset 0.038 causal, 0.021 smoothed. (With the tuning of ddd99aa: causal [0.018
    0.026 0.019 0.018], smoothed [0.018 0.021 0.011 0.010], onset 0.064 and 0.031.) Both carry
    a bias of -0.01 to -0.02 (the log's thrust curve, PWM steps and clock against the model)
    that no smoother removes, so the smoothed error is not half the causal one over the log;
    the checks are what held in both."""
    _, _, result, t, k_true = quad_step
    keep = t >= 1.0
    rms = {
        name: np.sqrt(np.mean((np.asarray(k) - k_true)[keep] ** 2, axis=0))
        for name, k in (("causal", result.k_hat), ("smoothed", result.k_smooth))
    }
    assert np.all(rms["smoothed"] < 1.1 * rms["causal"])
    assert rms["smoothed"][1] < 0.9 * rms["causal"][1]  # the faulty rotor
    onset = (t >= 6.0) & (t < 7.0)
    lag = {
        name: np.sqrt(np.mean((np.asarray(k)[:, 1] - k_true[:, 1])[onset] ** 2))
        for name, k in (("causal", result.k_hat), ("smoothed", result.k_smooth))
    }
    assert lag["smoothed"] < 0.6 * lag["causal"]


# ---------------------------------------------------------------- the reference of P


def capability(x_hat, rho, x_ref, epsilon, scale):
    err = x_hat - x_ref
    err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
    radius = epsilon * rho
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.maximum(1 - np.linalg.norm(err / scale, axis=1) / radius, 0.0)
    return np.where(radius > 0, p, 0.0)


def test_reference_of_p(quad_step):
    """A reference of NaN gives today's P exactly; a given one (hover at a set-point turning at
    0.3 rad/s, with the heading left free on half the rows) gives the P a NumPy check computes
    from the same estimates in the replay's per-state scales, for the causal and the smoothed
    series."""
    config, flight, result, _, _ = quad_step
    p = plan(config)
    spec = replay.build_spec(p, flight.dt)
    n = len(flight.x)
    nan = _core.run_replay(spec, flight.x, flight.f, np.full((n, 8), np.nan))
    for field in ("capability", "capability_smooth", "k_hat", "k_smooth"):
        np.testing.assert_array_equal(getattr(nan, field), getattr(result, field))
    reference = np.zeros((n, 8))
    reference[:, 3] = flight.x[0, 3] + 0.2  # h set-point
    reference[::2, 2] = np.nan  # heading free: psi_hat
    reference[:, 7] = np.nan  # climb rate free: v_h_hat
    reference[:, 6] = 0.3  # yaw-rate set-point, rad/s (height, heading: scale +inf)
    given = _core.run_replay(spec, flight.x, flight.f, reference)
    from_exact = config.assessment.capability_from == "exact"
    for x_hat, rho, cap in (
        ("x_hat", "rho_exact" if from_exact else "rho_fit", "capability"),
        ("x_smooth", "rho_exact_smooth" if from_exact else "rho_fit_smooth", "capability_smooth"),
    ):
        x = np.asarray(getattr(given, x_hat))
        x_ref = np.where(np.isnan(reference), 0.0, reference)
        x_ref[::2, 2] = x[::2, 2]
        x_ref[:, 7] = x[:, 7]
        scale = np.asarray(spec.assessment.state_scale)
        expected = capability(x, np.asarray(getattr(given, rho)), x_ref, p.epsilon, scale)
        np.testing.assert_allclose(getattr(given, cap), expected, rtol=0, atol=1e-12)
        assert np.max(np.abs(expected - getattr(result, cap))) > 0.01  # the reference counts
    with pytest.raises(ValueError, match=r"reference: expected \d+ x 8"):
        _core.run_replay(spec, flight.x, flight.f, reference[:-1])


# ---------------------------------------------------------------- the results file


def test_replay_file_holds_the_new_series(quad_step, tmp_path):
    """Written through formats.replay and read back: every new series, with its columns' scale
    and units."""
    import h5py

    config, flight, result, _, _ = quad_step
    out = tmp_path / "r.h5"
    arrays = write_result(out, flight, config, result)
    assert {*replay.CAUSAL_SERIES, *replay.SMOOTHED_SERIES} <= set(arrays)
    back = fmt.read(out)
    for key, values in arrays.items():
        np.testing.assert_array_equal(back.arrays[key], np.asarray(values), err_msg=key)
    assert back.units[fmt.SMOOTHED_K_STD].startswith("1 (standard deviation")
    assert back.units[fmt.ESTIMATE_INNOVATION_VARIANCE].startswith("(rad)^2")
    assert back.units[fmt.SMOOTHED_P] == "1"
    with h5py.File(out) as f:
        for key, scale in (
            (fmt.ESTIMATE_K_STD, "/rotor"),
            (fmt.SMOOTHED_K_STD, "/rotor"),
            (fmt.ESTIMATE_INNOVATION, "/state"),
            (fmt.ESTIMATE_INNOVATION_VARIANCE, "/state"),
            (fmt.SMOOTHED_X, "/state"),
            (fmt.SMOOTHED_D, "/channel"),
        ):
            assert f[key].dims[0][0].name == "/time" and f[key].dims[1][0].name == scale, key


def test_baseline_and_avx2_builds_agree(short_quad, tmp_path):
    """The core's 12 x 12 kernels (the filter's prior, the backward step) are built for the
    baseline x86-64 and for AVX2; QUADCAP_CPU=baseline runs the baseline ones on any CPU. A
    run in a process that forces them gives this process's series (the AVX2 builds where the
    CPU has them) to rounding: FMA and the lane order move only the last bits."""
    config, flight, _ = short_quad
    p = plan(config)
    here = _core.run_replay(replay.build_spec(p, flight.dt), flight.x, flight.f)
    assert here.smoothing_seconds > 0.0
    baseline = baseline_replay(config.text, flight.x, flight.f, flight.dt, tmp_path)
    for field in BASELINE_FIELDS:
        close(baseline[field], getattr(here, field), 1e-10, field)
