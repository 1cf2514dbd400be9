"""Accuracy of the enumeration guard (python/quadcap/recovery.py, docs/method.md §4.3): for each
airframe and N = 4 .. 8 at T = 0.8 s, the estimate's rows and seconds against the facet table
actually built (2 threads) in the same run, as ratios estimate / actual, and what the estimate
itself cost. Builds under a second are measured three times, estimate and build interleaved,
and the medians compared.

Run from the repository root:  python benchmarks/bench_guard.py [--quick]
(--quick leaves out the octocopter's N = 7 and 8: about 15 s and 1.5 GB, 1-2 min and 5 GB).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import quadcap
from quadcap import _core, recovery
from quadcap.recovery import recovery_system
from timing import recorded

AIRFRAMES = ("paper", "quad-x", "hexa-pnpnpn", "hexa-ppnnpn", "coaxial-y6", "octo")
STEPS = (4, 5, 6, 7, 8)


def measure(system: tuple, steps: int) -> tuple[int, float, recovery.EnumerationEstimate, float]:
    """(rows built, median build seconds, the estimate with the median of the estimated
    seconds, median seconds the estimate took)."""
    builds, guesses, costs = [], [], []
    rows = 0
    for _ in range(3):
        start = time.perf_counter()
        est = recovery.estimate_enumeration(system, 0.8, steps, threads=2)
        costs.append(time.perf_counter() - start)
        guesses.append(est.seconds)
        start = time.perf_counter()
        table = _core.FacetTable.recovery(*system, 0.8, steps, threads=2, max_rows=2**62)
        builds.append(time.perf_counter() - start)
        rows = int(table.size)
        del table
        if builds[-1] > 1.0:
            break
    median = statistics.median
    est = dataclasses.replace(est, seconds=median(guesses))
    return rows, median(builds), est, median(costs)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="no octocopter N = 7, 8")
    args = parser.parse_args()
    print("Enumeration guard: estimate / actual facet-table build, T = 0.8 s, 2 threads")
    print(
        f"   {'airframe':<12} {'N':>2} {'rows':>11} {'estimated':>11} {'ratio':>6} "
        f"{'build [s]':>10} {'estimated':>10} {'ratio':>6} {'estimate [s]':>12}  calibration N"
    )
    worst_rows, worst_time = 1.0, 1.0
    for name in AIRFRAMES:
        system = recovery_system(quadcap.airframe_preset(name))
        for n in STEPS:
            if args.quick and name == "octo" and n >= 7:
                continue
            rows, build, est, cost = measure(system, n)
            rows_ratio = est.rows / rows
            time_ratio = est.seconds / build
            worst_rows = max(worst_rows, rows_ratio, 1 / rows_ratio)
            timed = build >= 0.1
            if timed:
                worst_time = max(worst_time, time_ratio, 1 / time_ratio)
            print(
                f"   {name:<12} {n:>2} {rows:>11,} {est.rows:>11.4g} {rows_ratio:>6.2f} "
                f"{build:>10.4f} {est.seconds:>10.4f} {time_ratio:>6.2f}{'' if timed else '*'}"
                f" {cost:>12.3f}  {est.basis.removeprefix('extrapolated from N = ')}"
            )
    print(
        f"   worst factor: rows {worst_rows:.2f}, time {worst_time:.2f} (builds >= 0.1 s; "
        "* marks the shorter ones, timed to a few ms)"
    )


if __name__ == "__main__":
    with recorded(__file__):
        main()
