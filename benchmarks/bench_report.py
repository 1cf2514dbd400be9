"""Size and speed of `quadcap report`: the page of a 4-minute synthetic PX4 log
(benchmarks/long_log.py: body rates at 250 Hz, 59,946 rows), targets at most 3 MB and 2 s,
against the replay that wrote the file and the PNG figure of the same file (`quadcap plot`);
and a fleet of 24 such logs' results (24 pages and the fleet table), target 10 s on 2 cores,
against 24 replays.

    python benchmarks/bench_report.py [--minutes 4] [--repeats 3] [--fleet 24]

Sizes are printed against the results file and against BokehJS's core bundle, which every
page inlines.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import h5py
from long_log import long_log  # first: puts tests/ on the path
from quadcap import plotting, replay, report
from timing import best_of, recorded


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=4.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fleet", type=int, default=24)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        _, p, ulg = long_log(args.minutes, folder)
        results = folder / "long.h5"

        def run_replay() -> None:
            results.unlink(missing_ok=True)
            replay.write_results(replay.replay(ulg, p), results)

        run_replay()  # warm: facet table cache, imports
        t_replay = best_of(run_replay, args.repeats)[0]
        page = folder / "long.html"
        report.write_report([results], page)  # warm: Bokeh's imports, the inlined bundle
        t_page = best_of(lambda: report.write_report([results], page), args.repeats)[0]
        png = folder / "long.png"
        t_png = best_of(lambda: plotting.plot_results(results, png), args.repeats)[0]
        bundle = len(report._bokeh_resources().encode())
        size, h5 = page.stat().st_size, results.stat().st_size
        with h5py.File(results) as f:
            rows = f["time"].shape[0]

        fleet = folder / "fleet"
        fleet.mkdir()
        files = []
        for i in range(args.fleet):
            files.append(fleet / f"log{i:02d}.h5")
            shutil.copyfile(results, files[-1])
        t_fleet = best_of(lambda: report.write_report(files, fleet / "report.html"), 1)[0]
        fleet_bytes = sum(f.stat().st_size for f in fleet.glob("*.html"))

    print(f"log: {args.minutes:g} min, {rows} rows, results file {h5 / 1e6:.1f} MB")
    print(
        f"page: {size / 1e6:.2f} MB (target <= 3 MB) = {size / h5:.2f}x the results file; "
        f"BokehJS {bundle / 1e6:.2f} MB, data and markup {(size - bundle) / 1e6:.2f} MB"
    )
    print(
        f"page: {t_page:.2f} s (target <= 2 s) = {t_page / t_replay:.2f}x the replay "
        f"({t_replay:.2f} s), {t_page / t_png:.2f}x the PNG figure ({t_png:.2f} s)"
    )
    print(
        f"fleet of {args.fleet}: {t_fleet:.2f} s (target <= 10 s) = "
        f"{t_fleet / (args.fleet * t_replay):.2f}x {args.fleet} replays, "
        f"{fleet_bytes / 1e6:.0f} MB of pages"
    )
    sys.stdout.flush()


if __name__ == "__main__":
    with recorded(__file__):
        main()
