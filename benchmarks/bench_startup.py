"""Start-up of the CLI against the interpreter importing what it cannot do without.

Baseline: `python -c "import numpy, click"`; measured: `quadcap --help`, `quadcap acai --help`
and `python -c "import quadcap"`. Each is the median of REPEATS fresh processes in this run;
the target is within 2x of the baseline.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time

from timing import recorded

REPEATS = 15


def median_seconds(cmd: list[str]) -> float:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    quadcap = shutil.which("quadcap") or sys.exit("quadcap is not installed")
    baseline = median_seconds([sys.executable, "-c", "import numpy, click"])
    print(f"baseline  python -c 'import numpy, click'   {baseline * 1e3:7.1f} ms")
    for label, cmd in (
        ("quadcap --help", [quadcap, "--help"]),
        ("quadcap acai --help", [quadcap, "acai", "--help"]),
        ("python -c 'import quadcap'", [sys.executable, "-c", "import quadcap"]),
    ):
        t = median_seconds(cmd)
        print(f"{label:<40}  {t * 1e3:7.1f} ms  = {t / baseline:4.2f} x baseline")


if __name__ == "__main__":
    with recorded(__file__):
        main()
