"""Writing a simulated flight as a PX4 log (`quadcap simulate --ulog`) against the run itself.

The packaged px4-quadx scenario (20 s, rotor 2 steps to 0.7 at 8 s): the simulation, then the
ULog file written from the run in memory and from its streamed results file (what the command
does), then `quadcap replay` of that log; each as a ratio against the simulation of the same
run (best of three).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from quadcap import replay
from quadcap.config import named_config
from quadcap.scenario import plan, simulate, write_flight_log
from timing import best_of, recorded


def main() -> None:
    config = named_config("px4-quadx")
    p = plan(config)
    sim, run = best_of(lambda: simulate(p, seed=1), 3)
    print(f"simulate {config.sim.duration:g} s ({config.sim.steps} steps): {sim:.3f} s")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        held, _ = best_of(lambda: write_flight_log(run, out / "a.ulg"), 3)
        size = (out / "a.ulg").stat().st_size / 1e6
        print(f"write ULog from memory:        {held:.3f} s = {held / sim:.3f} x simulate, "
              f"{size:.2f} MB")  # fmt: skip
        streamed_run = simulate(p, seed=1, output=out / "r.h5")
        streamed, _ = best_of(
            lambda: write_flight_log(streamed_run, out / "b.ulg", out / "r.h5"), 3
        )
        print(f"write ULog from results file:  {streamed:.3f} s = {streamed / sim:.3f} x simulate")
        assessed, rep = best_of(lambda: replay.replay(out / "b.ulg", p), 3)
        events = [(e["rotor"], round(e["onset"], 2)) for e in rep.summary["events"]]
        print(f"replay of the log:             {assessed:.3f} s = {assessed / sim:.3f} x simulate, "
              f"events {events}")  # fmt: skip


if __name__ == "__main__":
    with recorded(__file__):
        main()
