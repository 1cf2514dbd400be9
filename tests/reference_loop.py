"""NumPy reference of the 1 kHz assessment loop (the C++ `ScenarioRun`), written from
docs/method.md §3, 5
and 7 and kept slow and plain on purpose. Tests feed it the noise the C++ loop drew."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from quadcap.airframe import Airframe
from quadcap.scenario import health_schedules
from quadcap.specs import Plan, per_step_tuning
from scipy.optimize import lsq_linear

TILT_FLOOR = 0.1


def wrap(a: float) -> float:
    return a - 2 * np.pi * np.floor((a + np.pi) / (2 * np.pi))


def schedule(times: tuple[float, ...], health: tuple[float, ...], t: float) -> float:
    if t < times[0]:
        return health[0]
    j = max(i for i, ti in enumerate(times) if ti <= t)
    if j == len(times) - 1:
        return health[j]
    w = (t - times[j]) / (times[j + 1] - times[j])
    return health[j] + w * (health[j + 1] - health[j])


def derivative(x: np.ndarray, u: np.ndarray, mass: float, g: float, inertia) -> np.ndarray:
    phi, theta, _, _, p, q, r, v = x
    jx, jy, jz = inertia
    s = q * np.sin(phi) + r * np.cos(phi)
    return np.array(
        [
            p + np.tan(theta) * s,
            q * np.cos(phi) - r * np.sin(phi),
            s / np.cos(theta),
            v,
            ((jy - jz) * q * r + u[1]) / jx,
            ((jz - jx) * p * r + u[2]) / jy,
            ((jx - jy) * p * q + u[3]) / jz,
            np.cos(phi) * np.cos(theta) * u[0] / mass - g,
        ]
    )


def jacobian(x: np.ndarray, u: np.ndarray, mass: float, inertia) -> np.ndarray:
    """d(derivative)/dx by hand (the tests check it against finite differences)."""
    phi, theta, _, _, p, q, r, _ = x
    jx, jy, jz = inertia
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    tt = st / ct
    s, sp = q * sf + r * cf, q * cf - r * sf
    a = np.zeros((8, 8))
    a[0, [0, 1, 4, 5, 6]] = [tt * sp, s / ct**2, 1, tt * sf, tt * cf]
    a[1, [0, 5, 6]] = [-s, cf, -sf]
    a[2, [0, 1, 5, 6]] = [sp / ct, s * tt / ct, sf / ct, cf / ct]
    a[3, 7] = 1
    a[4, [5, 6]] = [(jy - jz) * r / jx, (jy - jz) * q / jx]
    a[5, [4, 6]] = [(jz - jx) * r / jy, (jz - jx) * p / jy]
    a[6, [4, 5]] = [(jx - jy) * q / jz, (jx - jy) * p / jz]
    a[7, [0, 1]] = [-sf * ct * u[0] / mass, -cf * st * u[0] / mass]
    return a


@dataclass
class Reference:
    airframe: Airframe
    plan: Plan
    margin: Callable[[np.ndarray], float] | None = None
    out: dict[str, list] = field(default_factory=dict)

    def __post_init__(self) -> None:
        af, c = self.airframe, self.plan.config
        self.mass, self.g, self.inertia = af.mass, af.gravity, af.inertia
        self.bf, self.f_min, self.f_max = af.B_f, af.f_min, af.f_max
        self.m = af.rotor_count
        self.pinv = np.linalg.pinv(self.bf)
        self.kp, self.kd = c.controller.gains[:, 0], c.controller.gains[:, 1]
        q, r_d = per_step_tuning(c, c.sim.dt)
        self.qd = np.concatenate([np.zeros(4), q, r_d])
        self.r = c.estimator.r
        self.p0 = np.diag(c.estimator.p0)
        self.schedules = [(f.times, f.health) for f in health_schedules(c.faults, self.m)]
        self.separable = self.m == 4
        self.h_ref, self.psi_ref = c.controller.h_ref, c.controller.psi_ref
        self.guard_fraction, self.tie_break = c.estimator.guard, c.estimator.tie_break
        self.fit = self.plan.fit
        self.capability_from = c.assessment.capability_from
        self.epsilon = self.plan.epsilon
        self.sim = c.sim
        self.x_ref = np.zeros(8)
        self.x_ref[2], self.x_ref[3] = self.psi_ref, self.h_ref

    # ------------------------------------------------------------ the loop's parts

    def control(self, x: np.ndarray) -> np.ndarray:
        s = self
        tilt = max(np.cos(x[0]) * np.cos(x[1]), TILT_FLOOR)
        u = np.array(
            [
                self.mass * self.g / tilt + self.kp[0] * (s.h_ref - x[3]) - self.kd[0] * x[7],
                -self.kp[1] * x[0] - self.kd[1] * x[4],
                -self.kp[2] * x[1] - self.kd[2] * x[5],
                self.kp[3] * wrap(s.psi_ref - x[2]) - self.kd[3] * x[6],
            ]
        )
        return np.clip(self.pinv @ u, self.f_min, self.f_max)

    def rk4(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        f = lambda y: derivative(y, u, self.mass, self.g, self.inertia)  # noqa: E731
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def ekf_predict(self, xa: np.ndarray, p: np.ndarray, u_c: np.ndarray, dt: float):
        x, d = xa[:8], xa[8:]
        u = u_c - d
        f = np.eye(12)
        f[:8, :8] += dt * jacobian(x, u, self.mass, self.inertia)
        jx, jy, jz = self.inertia
        f[4, 9], f[5, 10], f[6, 11] = -dt / jx, -dt / jy, -dt / jz
        f[7, 8] = -dt * np.cos(x[0]) * np.cos(x[1]) / self.mass
        xa = xa.copy()
        xa[:8] = x + dt * derivative(x, u, self.mass, self.g, self.inertia)
        return xa, f @ p @ f.T + np.diag(self.qd)

    def ekf_update(self, xa: np.ndarray, p: np.ndarray, y: np.ndarray):
        h = np.hstack([np.eye(8), np.zeros((8, 4))])
        s = h @ p @ h.T + np.diag(self.r)
        gain = p @ h.T @ np.linalg.inv(s)
        xa = xa + gain @ (y - xa[:8])
        p = (np.eye(12) - gain @ h) @ p
        return xa, 0.5 * (p + p.T)

    def rotor_health(
        self, k_prev: np.ndarray, d: np.ndarray, f_c: np.ndarray, p_dd: np.ndarray
    ) -> np.ndarray:
        s = self
        guard = s.guard_fraction * self.f_max
        informative = f_c > guard
        if self.separable:
            lost = np.linalg.solve(self.bf, d)
            k = k_prev.copy()
            k[informative] = np.clip(1 - lost[informative] / f_c[informative], 0, 1)
            return k
        # min (A e - d)^T W (A e - d) + w^2 ||e - e_prev||^2 over e in [0, 1], held rotors
        # fixed, A = B_f diag(f_c), W = P_dd[0, 0] P_dd^-1 = U^T U (whitened rows U A)
        e_prev = 1 - k_prev
        a = self.bf * f_c
        u = np.linalg.cholesky(p_dd[0, 0] * np.linalg.inv(p_dd)).T
        w = s.tie_break
        free = informative
        rhs = d - a[:, ~free] @ e_prev[~free]
        big_a = np.vstack([u @ a[:, free], w * np.eye(free.sum())])
        big_b = np.concatenate([u @ rhs, w * e_prev[free]])
        e = e_prev.copy()
        if free.any():
            e[free] = lsq_linear(big_a, big_b, bounds=(0, 1), method="bvls", tol=1e-14).x
        return np.clip(1 - e, 0, 1)

    def assess(self, xa: np.ndarray, k_hat: np.ndarray) -> tuple[float, float, float]:
        s = self
        rho_exact = self.margin(k_hat) if self.margin else np.nan
        tau = np.prod(k_hat)
        c = s.fit.coefficients
        if s.fit.family == "multilinear":
            from scipy.interpolate import RegularGridInterpolator

            m = len(k_hat)
            values = c.reshape((len(s.fit.grid),) * m)
            interp = RegularGridInterpolator(
                (s.fit.grid,) * m, values, bounds_error=False, fill_value=None
            )
            rho_fit = float(interp(k_hat[None, :])[0])
        elif s.fit.family == "quadratic":
            rho_fit = c[0] * tau**2 + c[1] * tau + c[2]
        elif s.fit.family == "double_exponential":
            rho_fit = c[0] * np.exp(c[1] * tau) + c[2] * np.exp(c[3] * tau)
        else:
            wt = c[5] * tau
            rho_fit = (
                c[0]
                + c[1] * np.cos(wt)
                + c[2] * np.sin(wt)
                + c[3] * np.cos(2 * wt)
                + c[4] * np.sin(2 * wt)
            )
        err = xa[:8] - self.x_ref
        err[2] = wrap(err[2])
        rho = rho_exact if s.capability_from == "exact" else rho_fit
        radius = s.epsilon * rho
        cap = max(1 - np.linalg.norm(err) / radius, 0.0) if radius > 0 else 0.0
        return cap, rho_fit, rho_exact

    # ------------------------------------------------------------ the loop

    def run(self, process_noise: np.ndarray, measurement_noise: np.ndarray) -> dict:
        s = self.sim
        dt, n = s.dt, len(process_noise)
        x = s.initial_state.astype(float).copy()
        xa = np.concatenate([x, np.zeros(4)])
        p = self.p0.copy()
        k_hat = np.ones(self.m)
        cap, rho_fit, rho_exact = self.assess(xa, k_hat)
        rec: dict[str, list] = {
            key: []
            for key in (
                "time",
                "x",
                "k",
                "x_hat",
                "d_hat",
                "k_hat",
                "f_c",
                "P",
                "rho_fit",
                "rho_exact",
            )
        }
        crash_time = np.nan
        for i in range(n):
            t = i * dt
            k = np.array([schedule(ts, ks, t) for ts, ks in self.schedules])
            f_c = self.control(xa[:8])
            for key, v in (
                ("time", t),
                ("x", x),
                ("k", k),
                ("x_hat", xa[:8]),
                ("d_hat", xa[8:]),
                ("k_hat", k_hat),
                ("f_c", f_c),
                ("P", cap),
                ("rho_fit", rho_fit),
                ("rho_exact", rho_exact),
            ):
                rec[key].append(np.copy(v))
            x = self.rk4(x, self.bf @ (k * f_c), dt)
            x[4:] += process_noise[i]
            if (
                not np.all(np.isfinite(x))
                or max(abs(x[0]), abs(x[1])) > s.attitude_limit
                or x[3] < s.ground
            ):
                crash_time = (i + 1) * dt
                break
            y = x + measurement_noise[i]
            xa, p = self.ekf_predict(xa, p, self.bf @ f_c, dt)
            xa, p = self.ekf_update(xa, p, y)
            k_hat = self.rotor_health(k_hat, xa[8:], f_c, p[8:, 8:])
            cap, rho_fit, rho_exact = self.assess(xa, k_hat)
        out = {key: np.array(v) for key, v in rec.items()}
        out["crash_time"] = np.array(crash_time)
        return out
