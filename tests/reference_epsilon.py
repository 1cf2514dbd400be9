"""NumPy reference of one epsilon trial (the C++ `run_trials`), written from docs/method.md §3 and
6.2 and
the stream definition in montecarlo.hpp; plain and slow on purpose."""

from __future__ import annotations

import numpy as np
from reference_loop import TILT_FLOOR, derivative, wrap

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15


def mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


class Stream:
    """SplitMix64 started at mix64(mix64(seed) + (trial + 1) * golden)."""

    def __init__(self, seed: int, trial: int) -> None:
        self.state = mix64((mix64(seed) + (trial + 1) * GOLDEN) & MASK)
        self.spare: float | None = None

    def uniform(self) -> float:
        self.state = (self.state + GOLDEN) & MASK
        return (mix64(self.state) >> 11) * 2.0**-53

    def normal(self) -> float:
        if self.spare is not None:
            out, self.spare = self.spare, None
            return out
        while True:
            u, v = 2.0 * self.uniform() - 1.0, 2.0 * self.uniform() - 1.0
            s = u * u + v * v
            if 0.0 < s < 1.0:
                break
        scale = np.sqrt(-2.0 * np.log(s) / s)
        self.spare = v * scale
        return u * scale


def initial_error(seed: int, trial: int, radius: float) -> np.ndarray:
    stream = Stream(seed, trial)
    direction = np.array([stream.normal() for _ in range(8)])
    return direction * (radius * stream.uniform() / np.linalg.norm(direction))


def control(p, x: np.ndarray) -> np.ndarray:
    """The PD of docs/method.md §7 or u = feed-forward - K e, both with the tilt-compensated m g."""
    tilt = max(np.cos(x[0]) * np.cos(x[1]), TILT_FLOOR)
    hover = p.airframe.mass * p.airframe.gravity / tilt
    if p.controller == "lqr":
        e = x.copy()
        e[2], e[3] = wrap(x[2] - p.psi_ref), x[3] - p.h_ref
        u = -p.lqr_gain @ e
        u[0] += hover
        return u
    kp, kd = p.pd_gains[:, 0], p.pd_gains[:, 1]
    return np.array(
        [
            hover + kp[0] * (p.h_ref - x[3]) - kd[0] * x[7],
            -kp[1] * x[0] - kd[1] * x[4],
            -kp[2] * x[1] - kd[2] * x[5],
            kp[3] * wrap(p.psi_ref - x[2]) - kd[3] * x[6],
        ]
    )


def trial(p, e0: np.ndarray) -> tuple[np.ndarray, bool]:
    """(final error, crashed) of one trial of a `quadcap.epsilon.TrialProblem`."""
    x_ref = np.zeros(8)
    x_ref[2], x_ref[3] = p.psi_ref, p.h_ref
    af = p.airframe
    pinv = np.linalg.pinv(af.B_f)
    x = x_ref + e0
    crashed = False
    for _ in range(round(p.horizon / p.dt)):
        f = np.clip(pinv @ control(p, x), af.f_min, af.f_max)
        u = af.B_f @ f

        def rate(y: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            return derivative(y, u, af.mass, af.gravity, af.inertia)

        k1 = rate(x)
        k2 = rate(x + 0.5 * p.dt * k1)
        k3 = rate(x + 0.5 * p.dt * k2)
        k4 = rate(x + p.dt * k3)
        x = x + p.dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(x)) or max(abs(x[0]), abs(x[1])) > p.attitude_limit:
            crashed = True
            break
    e = x - x_ref
    e[2] = wrap(e[2])
    return e, crashed
