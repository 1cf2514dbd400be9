"""NumPy reference of the replay loop (the C++ `run_replay`), built from the parts of the
reference simulation loop (tests/reference_loop.py): the same EKF, k_hat and rho_hat/P steps,
driven by measured states and thrust commands instead of a simulated truth; then the
Rauch-Tung-Striebel smoother over the filter's steps, k_hat and P at the smoothed estimate, and
the standard deviation of k_hat from the covariance of d. P's distance is taken in the replay's
per-state scales (quadcap.specs.capability_scale, as replay.build_spec gives the core)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from quadcap import replay
from quadcap.formats import replay as fmt
from quadcap.scenario import Plan
from quadcap.specs import capability_scale, per_step_tuning
from reference_loop import Reference, jacobian, wrap
from scipy.linalg import sqrtm

KEYS = ("x_hat", "d_hat", "k_hat", "k_std", "P", "rho_fit", "rho_exact", "x_error")


def transition(ref: Reference, xa: np.ndarray, u_c: np.ndarray, dt: float) -> np.ndarray:
    """The EKF's transition Jacobian F = I + dt G at (xa, u_c) (as in ekf_predict)."""
    x, d = xa[:8], xa[8:]
    f = np.eye(12)
    f[:8, :8] += dt * jacobian(x, u_c - d, ref.mass, ref.inertia)
    jx, jy, jz = ref.inertia
    f[4, 9], f[5, 10], f[6, 11] = -dt / jx, -dt / jy, -dt / jz
    f[7, 8] = -dt * np.cos(x[0]) * np.cos(x[1]) / ref.mass
    return f


def walk_covariances(ref: Reference, r_d: np.ndarray, walk: np.ndarray) -> np.ndarray:
    """Per-step covariance of the fault walk (N x 4 x 4) for per-rotor factors walk (N x m):
    R_d^1/2 G diag(s) G^T R_d^1/2, G = (B_f B_f^T)^-1/2 B_f (scipy's matrix square root)."""
    g = np.real(sqrtm(np.linalg.inv(ref.bf @ ref.bf.T))) @ ref.bf
    root = np.sqrt(r_d)[:, None] * g
    return np.einsum("ij,nj,kj->nik", root, walk, root)


def predict(ref: Reference, xa, p, u_c, dt, q_d=None, drift=None):
    """The EKF prior, with the fault walk's covariance q_d instead of diag(R_d) if given, from
    d + drift (a known change of d at the start of the step) if given."""
    if drift is not None:
        xa = np.concatenate([xa[:8], xa[8:] + drift])
    x_p, p_p = ref.ekf_predict(xa, p, u_c, dt)
    if q_d is not None:
        p_p = p_p.copy()
        p_p[8:, 8:] += q_d - np.diag(ref.qd[8:])
    return x_p, p_p


def rts(
    ref: Reference,
    xs: np.ndarray,
    ps: np.ndarray,
    u_c: np.ndarray,
    dt: float,
    q_d=None,
    drift=None,
):
    """Smoothed means and covariances from the filter's posteriors xs (N x 12), ps (N x 12 x
    12) and the commands u_c (N x 4, row i held from t_i); q_d: the fault walk's covariance of
    each step (N x 4 x 4), or None (diag(R_d)); drift: each step's known change of d (N x 4),
    or None."""
    xs, ps = xs.copy(), ps.copy()
    zero = np.zeros(4)
    for i in range(len(xs) - 2, -1, -1):
        shift = zero if drift is None else drift[i]
        xa = np.concatenate([xs[i, :8], xs[i, 8:] + shift])  # d + drift, held over the step
        x_p, p_p = predict(ref, xa, ps[i], u_c[i], dt, None if q_d is None else q_d[i])
        f = transition(ref, xa, u_c[i], dt)
        c = ps[i] @ f.T @ np.linalg.inv(p_p)
        xs[i] = xs[i] + c @ (xs[i + 1] - x_p)
        p = ps[i] + c @ (ps[i + 1] - p_p) @ c.T
        ps[i] = 0.5 * (p + p.T)
    return xs, ps


def k_std(ref: Reference, p_dd: np.ndarray, f_c: np.ndarray) -> np.ndarray:
    """sqrt(diag(M P_dd M^T)) of the health fit linearised at its solution: M = diag(1/f_c)
    B_f^-1 (four rotors), else (A^T W A + w^2 I)^-1 A^T W with A = B_f diag(f_c) over the rotors
    the guard does not hold and W = P_dd[0, 0] P_dd^-1; held rotors NaN."""
    free = f_c > ref.guard_fraction * ref.f_max
    out = np.full(ref.m, np.nan)
    if ref.separable:
        m = np.linalg.inv(ref.bf) / f_c[:, None]
    else:
        a = ref.bf[:, free] * f_c[free]
        wa = p_dd[0, 0] * np.linalg.solve(p_dd, a)
        m = np.linalg.solve(a.T @ wa + ref.tie_break**2 * np.eye(free.sum()), wa.T)
        m_full = np.full((ref.m, 4), np.nan)
        m_full[free] = m
        m = m_full
    cov = m @ p_dd @ m.T
    out[free] = np.sqrt(np.diag(cov)[free])
    return out


def replay_reference(
    plan: Plan,
    measured: np.ndarray,
    thrust: np.ndarray,
    dt: float,
    margin=None,
    reference: np.ndarray | None = None,
    smooth: bool = False,
    walk: np.ndarray | None = None,
    follow_commands: bool = True,
    scale: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The causal series by KEYS, the innovations and their variances, the filter's posterior
    covariances `cov`, each step's known change of d `drift`; with `smooth`, the same KEYS with
    the suffix `_smooth`; walk: per-rotor factors on the fault walk (N x m), follow_commands:
    d moves by B_f diag(1 - k_hat_i) (f_c,i - f_c,i-1) at t_i, as run_replay's; scale: P's
    per-state scales (None: capability_scale of the plan)."""
    ref = Reference(plan.config.airframe, plan, margin)
    scale = capability_scale(plan) if scale is None else np.asarray(scale, dtype=float)
    q, r_d = per_step_tuning(plan.config, dt)
    ref.qd = np.concatenate([np.zeros(4), q, r_d])
    n = len(measured)
    q_d = None if walk is None else walk_covariances(ref, r_d, walk)

    def assess(xa, k_hat, i):
        x_ref = np.zeros(8)
        x_ref[[2, 3, 7]] = xa[[2, 3, 7]]  # level flight along the estimated vertical path
        if reference is not None:
            given = np.isfinite(reference[i])
            x_ref[given] = reference[i][given]
        ref.x_ref = x_ref
        error = xa[:8] - x_ref  # what P measures against its ball, yaw wrapped
        error[2] = wrap(error[2])
        _, rho_fit, rho_exact = ref.assess(xa, k_hat)
        radius = ref.epsilon * (rho_exact if ref.capability_from == "exact" else rho_fit)
        distance = np.linalg.norm(error / scale)  # +inf scale: the state is left out
        cap = max(1.0 - distance / radius, 0.0) if radius > 0 else 0.0
        return cap, rho_fit, rho_exact, error

    xa = np.concatenate([measured[0], np.zeros(4)])
    p = ref.p0.copy()
    k_hat = np.ones(ref.m)
    assessed = assess(xa, k_hat, 0)
    std = np.full(ref.m, np.nan)
    rec: dict[str, list] = {k: [] for k in KEYS}
    innovation = np.full((n, 8), np.nan)
    variance = np.full((n, 8), np.nan)
    covs = []
    drift = np.zeros((n, 4))
    for i in range(n):
        for key, v in zip(KEYS, (xa[:8], xa[8:], k_hat, std, *assessed), strict=True):
            rec[key].append(np.copy(v))
        covs.append(p)
        if i + 1 == n:
            break
        if follow_commands and i > 0:
            drift[i] = ref.bf @ ((1.0 - k_hat) * (thrust[i] - thrust[i - 1]))
        q = None if q_d is None else q_d[i]
        xa, p = predict(ref, xa, p, ref.bf @ thrust[i], dt, q, drift[i])
        innovation[i + 1] = measured[i + 1] - xa[:8]
        variance[i + 1] = np.diag(p)[:8] + ref.r
        xa, p = ref.ekf_update(xa, p, measured[i + 1])
        k_hat = ref.rotor_health(k_hat, xa[8:], thrust[i], p[8:, 8:])
        std = k_std(ref, p[8:, 8:], thrust[i])
        assessed = assess(xa, k_hat, i + 1)
    out = {k: np.array(v) for k, v in rec.items()}
    out["innovation"], out["innovation_variance"] = innovation, variance
    out["cov"], out["drift"] = np.array(covs), drift
    if not smooth:
        return out
    u_c = thrust @ ref.bf.T
    xs, ps = rts(ref, np.hstack([out["x_hat"], out["d_hat"]]), out["cov"], u_c, dt, q_d, drift)
    smoothed: dict[str, list] = {k: [] for k in KEYS}
    k_hat = np.ones(ref.m)
    for i in range(n):
        f_c = thrust[max(i - 1, 0)]  # the command k at t_i is fitted with (row 0: its own)
        k_hat = ref.rotor_health(k_hat, xs[i, 8:], f_c, ps[i, 8:, 8:])
        values = (xs[i, :8], xs[i, 8:], k_hat, k_std(ref, ps[i, 8:, 8:], f_c))
        for key, v in zip(KEYS, (*values, *assess(xs[i], k_hat, i)), strict=True):
            smoothed[key].append(np.copy(v))
    out.update({f"{k}_smooth": np.array(v) for k, v in smoothed.items()})
    out["cov_smooth"] = ps
    return out


def write_result(out: Path, flight, config, result) -> dict[str, np.ndarray]:
    """The replay file (formats.replay) of one C++ `run_replay` result, every series it holds,
    with the least summary a replay file holds (no events, nothing assessed) and an empty
    assessment; the arrays written."""
    arrays = {fmt.MEASURED_X: flight.x, **replay.result_arrays(result), fmt.COMMAND_F: flight.f}
    fmt.write(
        out,
        time=flight.time,
        arrays=arrays,
        command=flight.command,
        command_topic=flight.command_topic,
        identity=flight.identity,
        summary={
            "estimate": "smoothed",
            "control_lost": None,
            "events": [],
            "capability_min": None,
            "rho_hat_exact_min": None,
        },
        assessment={},
        rho_units="1",
        config_text=config.text,
    )
    return arrays


def cusum_events(
    time: np.ndarray, loss: np.ndarray, sigma: np.ndarray, ok: np.ndarray, rule
) -> list[tuple[int, int, bool, int, int | None]]:
    """The two-sided CUSUM of quadcap.diagnosis._cusum_events as the plain recursion, row by
    row: g = max(0, g + step), the onset (end) the row after the last reset when g crosses
    rule.evidence; a row that is not `ok` closes an active event and restarts the detector."""
    weight = np.diff(time, append=time[-1]) / sigma
    ref = 0.5 * rule.min_loss
    events: list[tuple[int, int, bool, int, int | None]] = []
    g, zero, onset, active, total, count, alarm = 0.0, 0, 0, False, 0.0, 0, 0
    for i in range(len(time)):
        if not ok[i]:
            if active:
                events.append((onset, i, True, alarm, None))
            g, zero, active = 0.0, i + 1, False
            continue
        if active:
            total, count = total + loss[i], count + 1
            step = 0.5 * total / count - loss[i]
        else:
            step = loss[i] - ref
        g += step * weight[i]
        if g <= 0.0:
            g, zero = 0.0, i + 1
        elif g > rule.evidence:
            if active:
                events.append((onset, zero, False, alarm, i))
            else:
                onset, alarm = zero, i
                total, count = float(np.sum(loss[onset : i + 1])), i + 1 - onset
            active, g, zero = not active, 0.0, i + 1
    if active:
        events.append((onset, len(time), True, alarm, None))
    return events


BASELINE_FIELDS = ("x_smooth", "k_smooth", "k_std_smooth", "x_hat", "k_hat")
BASELINE_RUN = """
import sys
import numpy as np
from quadcap import _core, replay
from quadcap.config import parse_config
from quadcap.scenario import plan
from quadcap.schema import read_yaml
folder, dt, repeats = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
spec = replay.build_spec(plan(parse_config(read_yaml(folder + "/config.yaml"))), dt)
data = np.load(folder + "/flight.npz")
runs = [_core.run_replay(spec, data["x"], data["f"]) for _ in range(repeats)]
fields = {name: getattr(runs[-1], name) for name in sys.argv[4].split(",")}
np.savez(folder + "/baseline.npz", smoothing_seconds=min(r.smoothing_seconds for r in runs),
         **fields)
"""


def baseline_replay(
    config_text: str, x: np.ndarray, f: np.ndarray, dt: float, folder: Path, repeats: int = 1
) -> dict[str, np.ndarray]:
    """`_core.run_replay` of a log `repeats` times in a process whose core runs its baseline
    x86-64 kernels (QUADCAP_CPU=baseline, read when the core loads): the last run's
    BASELINE_FIELDS and the least `smoothing_seconds`, through files in `folder`."""
    np.savez(folder / "flight.npz", x=x, f=f)
    (folder / "config.yaml").write_text(config_text)
    subprocess.run(
        [sys.executable, "-c", BASELINE_RUN, str(folder), repr(dt), str(repeats),
         ",".join(BASELINE_FIELDS)],
        env={**os.environ, "QUADCAP_CPU": "baseline"}, check=True, timeout=600,
    )  # fmt: skip
    with np.load(folder / "baseline.npz") as data:
        return {name: data[name] for name in data.files}
