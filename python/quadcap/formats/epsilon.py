"""The results file of `quadcap epsilon` (kind `epsilon`).

/trial                       (trials,) trial numbers 0..S-1, dimension scale
/state                       dimension scale of the state names
/initial_error, /final_error (trials, 8) x0 - x_ref and x(T) - x_ref (yaw wrapped), state units
/final_error_norm            (trials,) raw state norm
/success, /crashed           (trials,) uint8
root attributes              kind, config, quadcap_version, seed, created, epsilon, ci_low,
                             ci_high, confidence, trials, successes, crashed, summary (JSON)
/settings attributes         airframe, controller, horizon_s, dt_s, rho, rho_source,
                             rho_steps, tolerance, tolerance_abs, norm, attitude_limit_rad,
                             h_ref_m, psi_ref_rad, sampling
/controller/pd_gains         (4, 2); /controller/lqr_gain (4, 8) for the LQR
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from quadcap.airframe import STATE_UNITS, STATES
from quadcap.formats import hdf5

KIND = "epsilon"
RESULT_ATTRS = ("epsilon", "ci_low", "ci_high", "confidence", "trials", "successes", "crashed")
ARRAYS = ("initial_error", "final_error", "final_error_norm", "success", "crashed")
NORM_NOTE = "Euclidean norm of the raw 8-D state error (rad, m, rad/s, m/s mixed, as the paper)"


def write(
    path: str | Path,
    *,
    arrays: dict[str, np.ndarray],
    summary: dict[str, Any],
    settings: dict[str, Any],
    pd_gains: np.ndarray,
    lqr_gain: np.ndarray | None,
    config_text: str,
    seed: int,
) -> None:
    with hdf5.create(path, KIND, config_text=config_text, seed=seed) as f:
        for key in RESULT_ATTRS:
            f.attrs[key] = summary[key]
        f.attrs["summary"] = json.dumps(summary)
        trials = len(arrays["success"])
        trial = hdf5.labels(f, "trial", np.arange(trials))
        state = hdf5.labels(f, "state", STATES)
        units = ", ".join(STATE_UNITS)
        ds = hdf5.series(f, "initial_error", arrays["initial_error"], units, dims=(trial, state))
        ds.attrs["definition"] = "x0 - x_ref (yaw error wrapped to [-pi, pi))"
        ds = hdf5.series(f, "final_error", arrays["final_error"], units, dims=(trial, state))
        ds.attrs["definition"] = "x(T) - x_ref, or at the crash step for crashed trials"
        ds = hdf5.series(
            f, "final_error_norm", arrays["final_error_norm"], "raw state norm", dims=(trial,)
        )
        ds.attrs["norm"] = NORM_NOTE
        hdf5.series(f, "success", arrays["success"].astype(np.uint8), "1 = success", dims=(trial,))
        hdf5.series(
            f, "crashed", arrays["crashed"].astype(np.uint8), "1 = attitude limit", dims=(trial,)
        )
        f.create_group("settings").attrs.update({**settings, "norm": NORM_NOTE})
        ctl = f.create_group("controller")
        hdf5.series(ctl, "pd_gains", pd_gains, "kp, kd per channel T, L, M, N")
        if lqr_gain is not None:
            hdf5.series(ctl, "lqr_gain", lqr_gain, "u [N, N m] per state unit")


def read_result(path: str | Path, option: str) -> dict[str, Any]:
    """epsilon, its interval, trials, seed and the settings of an epsilon file."""
    with hdf5.open_results(path, (KIND,), option) as f:
        hdf5.require(f, "settings", attrs=(*RESULT_ATTRS, "seed"))
        out = {k: f.attrs[k] for k in ("epsilon", "ci_low", "ci_high", "trials", "seed")}
        out.update(dict(f["settings"].attrs))
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in out.items()}


def read(path: str | Path, option: str = "RESULTS") -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The per-trial arrays (ARRAYS) and the summary of an epsilon file."""
    with hdf5.open_results(path, (KIND,), option) as f:
        hdf5.require(f, *ARRAYS)
        arrays = {key: hdf5.numbers(f, key)[()] for key in ARRAYS}
        return arrays, hdf5.summary(f)
