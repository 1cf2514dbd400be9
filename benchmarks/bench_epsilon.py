"""Speed of the epsilon Monte Carlo, with ratios against baselines run in the same
process: the NumPy reference trial (tests/reference_epsilon.py), one local worker against two,
and a Dask LocalCluster (127.0.0.1, in-process workers) against the local path.
Target: 1e4 trials of 0.8 s at 1 kHz in <= 1 s on the machine's two cores.

    python benchmarks/bench_epsilon.py [--trials 10000] [--repeats 3] [--controller pd]

Short on purpose (the machine is shared): best of a few repeats, the NumPy baseline runs a
handful of trials only.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from timing import best_of, recorded

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the reference trial

import reference_epsilon as ref  # noqa: E402
from conftest import loopback_cluster  # noqa: E402
from quadcap.config import load_config  # noqa: E402
from quadcap.epsilon import measure_epsilon, trial_problem  # noqa: E402
from quadcap.schema import packaged_config  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--controller", choices=["pd", "lqr"], default="pd")
    ap.add_argument("--numpy-trials", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()

    cfg = load_config(packaged_config("paper.yaml"))
    problem, _, _ = trial_problem(cfg, controller=args.controller)  # rho_T computed once here
    steps = round(problem.horizon / problem.dt)
    n, seed = args.trials, 2014

    def local(workers: int):
        return measure_epsilon(
            cfg, n, seed, controller=args.controller, workers=workers, rho=problem.rho
        )

    t1, run1 = best_of(lambda: local(1), args.repeats)
    t2, run2 = best_of(lambda: local(2), args.repeats)
    assert np.array_equal(run1.array("final_error"), run2.array("final_error"))

    e0 = run1.array("initial_error")
    t0 = time.perf_counter()
    for i in range(args.numpy_trials):
        ref.trial(problem, e0[i])
    t_np = (time.perf_counter() - t0) / args.numpy_trials

    per_step = t1 / (n * steps)
    print(
        f"paper quadrotor, {args.controller.upper()}: {n} trials x {steps} steps "
        f"(rho = {problem.rho:.4f}), epsilon = {run1.summary['epsilon']:.4f}"
    )
    print(f"  NumPy reference   {t_np * 1e3:9.2f} ms/trial  (baseline)")
    print(
        f"  C++, 1 worker     {t1 / n * 1e3:9.4f} ms/trial  {t_np / (t1 / n):8.0f}x the "
        f"NumPy reference; {per_step * 1e9:.0f} ns per 1 kHz step"
    )
    print(
        f"  C++, 2 workers    {t1:7.3f} s -> {t2:.3f} s for {n} trials: scaling 1 -> 2 workers "
        f"{t1 / t2:.2f}x (ideal 2.00x); target <= 1 s: {'met' if t2 <= 1.0 else 'NOT met'} "
        f"({t2:.3f} s)"
    )

    if args.no_dask:
        return
    try:
        import distributed
    except ImportError:
        print("  Dask: not installed (pip install 'quadcap[dask]'), skipped")
        return
    start = time.perf_counter()
    with loopback_cluster(distributed) as cluster:
        t_up = time.perf_counter() - start

        def remote():
            return measure_epsilon(
                cfg,
                n,
                seed,
                controller=args.controller,
                rho=problem.rho,
                scheduler=cluster.scheduler_address,
            )

        t_dask, run_d = best_of(remote, args.repeats)
    assert np.array_equal(run1.array("final_error"), run_d.array("final_error"))
    print(
        f"  Dask LocalCluster {t_dask:7.3f} s ({run_d.summary['chunks']} chunks, connect "
        f"included) vs local 2 workers {t2:.3f} s: {t_dask / t2:.2f}x, overhead "
        f"{(t_dask - t2) * 1e3:+.0f} ms; cluster start {t_up:.2f} s; same numbers: yes"
    )


if __name__ == "__main__":
    with recorded(__file__):
        main()
