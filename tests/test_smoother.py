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
from reference_replay import KEYS, replay_reference
from synthetic_log import BOOT_OFFSET, LogPlan, write_log

CPP_FIELDS = dict(
    zip(
        KEYS,
        ("x_hat", "d_hat", "k_hat", "k_std", "capability", "rho_fit", "rho_exact"),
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
