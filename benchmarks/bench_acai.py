"""ACAI speed: compiled core against the NumPy reference (tests/reference.py) in the same run.

    python benchmarks/bench_acai.py

Prints, per airframe, microseconds per call and the ratio against the vectorised NumPy reference,
for one `quadcap.acai` call from Python, one case of `quadcap.acai_batch`, and a no-op compiled
call with the same arguments (the cost of the Python call itself).
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np
import quadcap

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference as ref  # noqa: E402
from timing import recorded  # noqa: E402


def per_call(fn, number):
    """Best of 5 repeats, in microseconds per call."""
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def measure(b_f, lo, hi, g, eta):
    """(loop reference, vectorised reference, acai, batch per case, call overhead) in us."""
    one = np.ones((1, 1))  # kalman_rank on 1 x 1: what pybind11 and argument conversion cost
    return (
        per_call(lambda: ref.acai(b_f, lo, hi, g), 5),
        per_call(lambda: ref.acai_vectorised(b_f, lo, hi, g), 20),
        per_call(lambda: quadcap.acai(b_f, lo, hi, g), 2000),
        per_call(lambda: quadcap.acai_batch(b_f, lo, hi, g, eta), 3) / len(eta),
        per_call(lambda: quadcap.kalman_rank(one, one), 20000),
    )


def main() -> None:
    rng = np.random.default_rng(0)
    print(
        f"{'airframe':<12} {'m':>3} {'loop ref':>9} {'numpy ref':>9} {'acai us':>8} "
        f"{'x numpy':>8} {'batch us':>9} {'x numpy':>8} {'call overhead':>14}"
    )
    for name in ("quad-plus", "hexa-pnpnpn", "octo", "16 rotors"):
        if name == "16 rotors":  # the octocopter doubled, the copies on shorter arms
            base = quadcap.airframe_preset("octo")
            b_f = np.hstack([base.B_f, base.B_f * [[1], [0.8], [0.8], [-1]]])
            lo, hi, g = np.zeros(16), np.full(16, base.f_max[0]), base.hover_point
        else:
            af = quadcap.airframe_preset(name)
            b_f, lo, hi, g = af.B_f, af.f_min, af.f_max, af.hover_point
        m = b_f.shape[1]
        eta = rng.uniform(0.5, 1.0, size=(20000, m))
        eta[::10, rng.integers(m)] = 0.0  # every tenth case has a dead rotor
        loop_us, numpy_us, call_us, batch_us, overhead_us = measure(b_f, lo, hi, g, eta)
        print(
            f"{name:<12} {m:>3} {loop_us:>9.1f} {numpy_us:>9.1f} {call_us:>8.2f} "
            f"{numpy_us / call_us:>8.0f} {batch_us:>9.3f} {numpy_us / batch_us:>8.0f} "
            f"{overhead_us:>14.2f}"
        )
    print("us per evaluation; 'x numpy' = vectorised NumPy reference time / quadcap time")


if __name__ == "__main__":
    with recorded(__file__):
        main()
