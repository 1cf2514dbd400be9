"""Speed of the 1 kHz assessment loop, with ratios against baselines run in the same
process: the NumPy reference loop (tests/reference_loop.py) and the same loop with filterpy's
ExtendedKalmanFilter as the estimator. Targets: <= 2 us per step including the exact margin;
the 10 s paper scenario in <= 20 ms of compute.

    python benchmarks/bench_scenario.py [--repeats 15] [--baseline-seconds 1.0] [--config FILE]

Short on purpose (the machine is shared): the baselines run only the first second.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from timing import best_of, recorded

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the reference loop

import quadcap  # noqa: E402
from quadcap import _core  # noqa: E402
from quadcap.config import load_config  # noqa: E402
from quadcap.scenario import build_spec, plan  # noqa: E402
from quadcap.schema import packaged_config  # noqa: E402
from reference_loop import Reference, derivative, jacobian, schedule  # noqa: E402


class FilterpyLoop(Reference):
    """The reference loop with filterpy's ExtendedKalmanFilter doing predict and update."""

    def run(self, process_noise, measurement_noise):
        from filterpy.kalman import ExtendedKalmanFilter

        s = self.sim
        dt = s.dt
        ekf = ExtendedKalmanFilter(dim_x=12, dim_z=8)
        ekf.x = np.concatenate([s.initial_state, np.zeros(4)]).reshape(12, 1)
        ekf.P = self.p0.copy()
        ekf.Q = np.diag(self.qd)
        ekf.R = np.diag(self.r)
        h = np.hstack([np.eye(8), np.zeros((8, 4))])
        jx, jy, jz = self.inertia

        def predict_x(u_c):
            xa = ekf.x.ravel()
            x, d = xa[:8], xa[8:]
            u = u_c - d
            f = np.eye(12)
            f[:8, :8] += dt * jacobian(x, u, self.mass, self.inertia)
            f[4, 9], f[5, 10], f[6, 11] = -dt / jx, -dt / jy, -dt / jz
            f[7, 8] = -dt * np.cos(x[0]) * np.cos(x[1]) / self.mass
            ekf.F = f
            new = xa.copy()
            new[:8] = x + dt * derivative(x, u, self.mass, self.g, self.inertia)
            ekf.x = new.reshape(12, 1)

        ekf.predict_x = predict_x
        x = s.initial_state.astype(float).copy()
        k_hat = np.ones(self.m)
        out = []
        for i in range(len(process_noise)):
            t = i * dt
            k = np.array([schedule(ts, ks, t) for ts, ks in self.schedules])
            f_c = self.control(ekf.x.ravel()[:8])
            x = self.rk4(x, self.bf @ (k * f_c), dt)
            x[4:] += process_noise[i]
            y = x + measurement_noise[i]
            ekf.predict(self.bf @ f_c)
            ekf.update(y.reshape(8, 1), HJacobian=lambda _x: h, Hx=lambda xa: xa[:8])
            xa = ekf.x.ravel()
            k_hat = self.rotor_health(k_hat, xa[8:], f_c, ekf.P[8:, 8:])
            out.append(self.assess(xa, k_hat))
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--baseline-seconds", type=float, default=1.0)
    parser.add_argument("--config", default=str(packaged_config("paper.yaml")))
    args = parser.parse_args()

    config = load_config(args.config)
    af, s, p = config.airframe, config.sim, plan(config)
    spec = build_spec(p)
    steps = spec.steps

    def whole(profile=False):
        return _core.ScenarioRun(spec, 1, profile=profile).advance(steps)

    # C++: the whole scenario, GIL released, exact margin included.
    cpp = best_of(whole, args.repeats)[0]
    result = whole()
    cpp_step = cpp / steps
    profile = min(
        (whole(profile=True).profile for _ in range(args.repeats)),
        key=lambda p: p.dynamics + p.ekf + p.rotor_health + p.capability + p.margin,
    )

    # Baselines on the first seconds, fed the same noise.
    n = int(round(args.baseline_seconds / s.dt))
    noise = (np.asarray(result.process_noise)[:n], np.asarray(result.measurement_noise)[:n])

    def acai(k):
        return quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point)

    ref = Reference(af, p, acai)
    numpy_step = best_of(lambda: ref.run(*noise), 1)[0] / n
    fpy = FilterpyLoop(af, p, acai)
    filterpy_step = best_of(lambda: fpy.run(*noise), 1)[0] / n

    print(f"config: {args.config}  ({steps} steps of {s.dt * 1e3:g} ms, {af.rotor_count} rotors)")
    print(f"C++ loop, whole scenario:   {cpp * 1e3:8.2f} ms   ({cpp_step * 1e6:6.3f} us/step)")
    print(
        f"NumPy reference loop:       {numpy_step * 1e6:8.1f} us/step  "
        f"-> C++ is {numpy_step / cpp_step:7.0f}x faster"
    )
    print(
        f"filterpy EKF loop:          {filterpy_step * 1e6:8.1f} us/step  "
        f"-> C++ is {filterpy_step / cpp_step:7.0f}x faster"
    )
    print("per-step split (C++, profiled run, ns; noise drawing and recording not included):")
    parts = ("dynamics", "ekf", "rotor_health", "capability", "margin", "truth_margin")
    total = sum(getattr(profile, p) for p in parts)
    for p in parts:
        v = getattr(profile, p)
        print(f"  {p:<13} {v:8.1f}  ({100 * v / total:4.1f} %)")
    print(
        f"targets: <= 2 us/step -> {cpp_step * 1e6:.3f} us/step; "
        f"10 s scenario <= 20 ms -> {cpp * 1e3 * 10.0 / (steps * s.dt):.2f} ms"
    )


if __name__ == "__main__":
    with recorded(__file__):
        main()
