"""Writing a results file against simulating the run it holds.

A 60 s scenario (the paper quadrotor, hovering from a level start so that it does not crash,
60,000 steps): the simulation time, then the time to write its results file as quadcap does (no
filter) and, for the choice of that default, the same datasets with h5py's lzf and gzip filters.
Ratios are against the simulation time of the same run (target: write <= 0.1 s).
Last, the same run streaming to its file as `quadcap simulate` does, against
simulating in memory and then writing.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from quadcap.config import parse_config
from quadcap.scenario import plan, simulate, write_results
from quadcap.schema import packaged_config, read_yaml
from timing import recorded

ARRAYS = ("x", "x_hat", "d_hat", "k", "k_hat", "f_c", "capability", "rho_fit", "rho_exact")


def main() -> None:
    data = read_yaml(packaged_config("paper"))
    data["sim"]["duration"] = 60.0
    data["sim"]["initial_state"] = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "h": 10.0}
    data["faults"] = []
    p = plan(parse_config(data))
    start = time.perf_counter()
    run = simulate(p, seed=1)
    sim = time.perf_counter() - start
    steps = len(np.asarray(run.result.time))
    print(f"simulate 60 s ({steps} steps): {sim:.3f} s")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "r.h5"
        start = time.perf_counter()
        write_results(run, out)
        t = time.perf_counter() - start
        size = os.path.getsize(out) / 1e6
        print(f"write (quadcap, no filter):  {t:.3f} s = {t / sim:.3f} x simulate, {size:.1f} MB")
        start = time.perf_counter()
        simulate(p, seed=1, output=Path(folder) / "streamed.h5")
        streamed = time.perf_counter() - start
        print(
            f"simulate streaming to the file: {streamed:.3f} s = "
            f"{streamed / (sim + t):.2f} x simulate, then write"
        )
        for name in ("lzf", "gzip"):
            path = Path(folder) / f"{name}.h5"
            start = time.perf_counter()
            with h5py.File(path, "w") as f:
                for key in ARRAYS:
                    a = np.asarray(getattr(run.result, key))
                    f.create_dataset(key, data=a, compression=name, shuffle=True, chunks=True)
            t = time.perf_counter() - start
            size = os.path.getsize(path) / 1e6
            print(
                f"write ({name:<4} filter):      {t:.3f} s = {t / sim:.3f} x simulate, "
                f"{size:.1f} MB"
            )


if __name__ == "__main__":
    with recorded(__file__):
        main()
