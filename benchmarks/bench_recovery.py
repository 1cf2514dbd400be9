"""Benchmarks of rho_T (docs/method.md §4.3) and facet tables (docs/method.md §4.4), each figure
with its ratio against a baseline measured in the same run:

1. rho_T against N (paper quadrotor, T = 0.8 s, 2 threads) up to N = 20, against the vectorised
   NumPy reference of tests/reference_recovery.py (batched SVD over all subsets) where it fits
   in memory (N <= 5) and its measured rate extrapolated to C(4 N, 7) subsets beyond;
2. facet-table build time and rows for the packaged scenarios' airframes (and the octocopter at
   N = 8), against the direct rho_T enumeration of the same N;
3. per-step cost of the exact margin in the 1 kHz loop (CertifiedMargin along the run's k_hat,
   mean and worst step), against the full-table evaluation (FacetTable.margin) at the same k.

Run from the repository root:  python benchmarks/bench_recovery.py [--quick] [--octo8]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import quadcap  # noqa: E402
import reference_recovery as ref  # noqa: E402
from quadcap import _core, recovery  # noqa: E402
from quadcap.config import load_config  # noqa: E402
from quadcap.recovery import recovery_system, subset_count  # noqa: E402
from quadcap.scenario import build_spec, plan  # noqa: E402
from quadcap.schema import packaged_config  # noqa: E402
from timing import recorded  # noqa: E402

SCENARIOS = ("paper.yaml", "hexa-scenario.yaml", "octo-scenario.yaml")


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def rho_against_n(quick: bool) -> None:
    af = quadcap.airframe_preset("paper")
    system = recovery_system(af)
    print(f"1. rho_T against N, paper quadrotor, T = 0.8 s, {os.cpu_count()} cores")
    numpy_n5 = best(lambda: ref.recovery_degree(*system, 0.8, 5), 2)
    rate = subset_count(8, 4, 5) / numpy_n5
    print(f"   NumPy reference N = 5: {numpy_n5 * 1e3:.1f} ms ({rate:,.0f} subsets/s)")
    print(
        f"   {'N':>3} {'subsets':>15} {'rho_T':>9} {'C++ [s]':>10} {'NumPy [s]':>12} {'ratio':>9}"
    )
    for n in (2, 4, 5, 8, 12, 16) if quick else (2, 4, 5, 8, 12, 16, 20):
        start = time.perf_counter()
        rho = quadcap.recovery_degree(*system, 0.8, n, threads=2)
        cpp = time.perf_counter() - start
        if n <= 5:
            numpy = best(lambda n=n: ref.recovery_degree(*system, 0.8, n), 1)
            assert abs(ref.recovery_degree(*system, 0.8, n) - rho) < 1e-9
            mark = ""
        else:
            numpy, mark = subset_count(8, 4, n) / rate, " (extrap.)"
        print(
            f"   {n:>3} {subset_count(8, 4, n):>15,} {rho:>9.5f} {cpp:>10.4f} {numpy:>12.4g} "
            f"{numpy / cpp:>9.3g}x{mark}"
        )


def tables(octo8: bool) -> None:
    print("2. facet tables (build on 2 threads) against the direct rho_T of the same N")
    cases = [("paper", 8), ("hexa-pnpnpn", 5), ("hexa-pnpnpn", 8), ("octo", 4)]
    if octo8:
        cases.append(("octo", 8))
    for preset, n in cases:
        af = quadcap.airframe_preset(preset)
        system = recovery_system(af)
        start = time.perf_counter()
        table = _core.FacetTable.recovery(*system, 0.8, n, threads=2, max_rows=2**62)
        build = time.perf_counter() - start
        est = recovery.estimate_enumeration(system, 0.8, n, threads=2)
        direct = best(lambda s=system, n=n: quadcap.recovery_degree(*s, 0.8, n, threads=2), 1)
        print(
            f"   {preset:<12} N = {n}: {table.size:>11,} rows of {int(table.subsets):>14,} "
            f"subsets, built in {build:7.3f} s = {build / direct:5.2f} x direct rho_T "
            f"({direct:.3f} s); estimate {est.rows:.3g} rows, {est.seconds:.3g} s"
        )


def loop_margin() -> None:
    print("3. exact margin per 1 kHz step (C++ profile of the scenario run, k_hat and true k)")
    print("   against the full-table evaluation FacetTable.margin at 200 of the run's k_hat")
    for name in SCENARIOS:
        cfg = load_config(packaged_config(name))
        spec = build_spec(plan(cfg))
        runs = [_core.ScenarioRun(spec, 1, profile=True).advance(spec.steps) for _ in range(3)]
        run = min(runs, key=lambda r: r.profile.margin)
        k_hat = np.asarray(run.k_hat)
        table = spec.assessment.margin
        picks = k_hat[:: max(1, len(k_hat) // 200)]
        full = best(lambda t=table, p=picks: [t.margin(k) for k in p], 2) / len(picks)
        p = run.profile
        print(
            f"   {name:<20} {table.size:>7,} rows: k_hat mean {p.margin * 1e-3:7.3f} us, "
            f"worst {p.margin_worst * 1e-6:6.2f} ms, true k mean {p.truth_margin * 1e-3:6.3f} us; "
            f"full table {full * 1e6:9.1f} us -> mean x{full / (p.margin * 1e-9):,.0f}; "
            f"refills per level {list(run.margin_refills)[:4]}"
        )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="stop rho_T at N = 16")
    parser.add_argument("--octo8", action="store_true", help="also build the octocopter N = 8")
    args = parser.parse_args()
    rho_against_n(args.quick)
    tables(args.octo8)
    loop_margin()


if __name__ == "__main__":
    with recorded(__file__):
        main()
