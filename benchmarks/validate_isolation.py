"""Rotor isolation on six and eight rotors (docs/method.md §5.2): random single and double step
faults on hexa-scenario (PNPNPN) and octo-scenario, scored as tests/isolation_cases.py states.

    python benchmarks/validate_isolation.py [--cases 200] [--seed 2026]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import isolation_cases as ic  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    print(
        f"seed {args.seed}, {args.cases} cases per row; levels {ic.LEVELS}, scored from "
        f"{ic.FAULT_AT + ic.SETTLE} s to {ic.DURATION} s"
    )
    print(
        f"{'airframe':15} {'faults':>6} {'lowest k_hat':>12} {'named':>7} {'ambiguous':>9} "
        f"{'missed':>7} {'time':>6}"
    )
    for name in ic.AIRFRAMES:
        for faults in (1, 2):
            start = time.perf_counter()
            r = ic.rates(ic.draw_cases(name, faults, args.cases, args.seed + faults))
            print(
                f"{name:15} {faults:6d} {r['lowest']:12.1%} {r['named']:7.1%} "
                f"{r['among']:9.1%} {r['missed']:7.1%} {time.perf_counter() - start:5.1f}s"
            )


if __name__ == "__main__":
    main()
