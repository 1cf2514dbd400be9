"""Plotting a long results file: from its envelope (what `quadcap plot` does) against every row.

A level hover of the paper quadrotor for --seconds (default 600 s, 600,000 rows, about 180 MB)
streams to a file; then `plot_results` draws it twice, reading the envelope of
plotting.ENVELOPE spans (formats.simulation.read) and reading every row. The ratio is
every row / envelope of the same file; the peak memory of each (tracemalloc, a second
drawing) is printed too.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

from quadcap import plotting
from quadcap.config import parse_config
from quadcap.scenario import simulate
from timing import recorded


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=600.0)
    args = parser.parse_args()
    config = parse_config(
        {
            "airframe": {"preset": "paper"},
            "assessment": {"epsilon": 0.4},
            "sim": {
                "duration": args.seconds,
                "initial_state": {"phi": 0.0, "theta": 0.0, "h": 10.0},
            },
        }
    )
    with tempfile.TemporaryDirectory() as folder:
        results = Path(folder) / "long.h5"
        simulate(config, seed=1, output=results)
        size = results.stat().st_size / 1e6
        timings = {}
        for name, envelope in (("envelope", plotting.ENVELOPE), ("every row", 10**12)):
            plotting.ENVELOPE = envelope
            image = Path(folder) / f"{name}.png"
            start = time.perf_counter()
            plotting.plot_results(results, image)
            seconds = time.perf_counter() - start
            tracemalloc.start()  # a second drawing for the peak: tracing slows it down
            plotting.plot_results(results, image)
            peak = tracemalloc.get_traced_memory()[1] / 1e6
            tracemalloc.stop()
            timings[name] = seconds
            print(f"plot from {name:<9}: {seconds:.2f} s, peak {peak:.0f} MB ({size:.0f} MB file)")
        print(f"every row / envelope: {timings['every row'] / timings['envelope']:.2f}x")


if __name__ == "__main__":
    with recorded(__file__):
        main()
