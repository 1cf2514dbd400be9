"""Speed of `quadcap replay`: a 4-minute synthetic PX4 log (ULog, body rates at
250 Hz, attitude 100 Hz, position 50 Hz, PWM 100 Hz) end to end (read, align, assess, write
HDF5), target <= 1 s; and the assessment loop against its NumPy port (tests/
reference_replay.py) on the same log, target >= 100x.

    python benchmarks/bench_replay.py [--minutes 4] [--repeats 3] [--baseline-steps 1500]

Short on purpose (the machine is shared): the NumPy port runs only the first steps.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from long_log import arguments, long_log  # first: puts tests/ on the path
from quadcap import _core, flightlog, replay
from quadcap.scenario import exact_margin_table
from reference_replay import replay_reference
from timing import best_of, recorded


def main() -> None:
    args = arguments()
    with tempfile.TemporaryDirectory() as tmp:
        config, p, ulg = long_log(args.minutes, Path(tmp))
        out = Path(tmp) / "replay.h5"

        def end_to_end() -> None:
            out.unlink(missing_ok=True)
            replay.write_results(replay.replay(ulg, p), out)

        replay.replay(ulg, p)  # warm: facet table cache, imports
        total = best_of(end_to_end, args.repeats)[0]
        raw = flightlog.read_raw(ulg)
        read = best_of(lambda: flightlog.read_raw(ulg), args.repeats)[0]
        align = best_of(lambda: flightlog.align(raw, config.log, config.airframe.f_max), 3)[0]
        flight = flightlog.align(raw, config.log, config.airframe.f_max)
        spec = replay.build_spec(p, flight.dt)
        spec.smooth = False  # the causal loop, as its NumPy port (bench_smoother: the rest)
        loop = best_of(lambda: _core.run_replay(spec, flight.x, flight.f), args.repeats)[0]
        rep = replay.assess(p, flight)
        write = best_of(lambda: replay.write_results(rep, out), args.repeats)[0]
        size = out.stat().st_size

    steps = len(flight.time)
    n = min(args.baseline_steps, steps)
    table = exact_margin_table(config)  # cached: built before the clock starts, as for C++
    t0 = time.perf_counter()
    replay_reference(p, flight.x[:n], flight.f[:n], flight.dt, table.margin)
    numpy_step = (time.perf_counter() - t0) / n
    cpp_step = loop / steps

    print(f"log: {args.minutes:g} min, {steps} clock steps at {1 / flight.dt:.0f} Hz")
    print(f"end to end (read, align, assess, write): {total:.3f} s   (target <= 1 s)")
    print(
        f"  read {read:.3f} s, align {align:.3f} s, assess {loop:.3f} s, write {write:.3f} s"
        f" ({size / 1e6:.1f} MB)"
    )
    print(
        f"assessment loop: C++ {cpp_step * 1e6:.2f} us/step, NumPy port "
        f"{numpy_step * 1e6:.0f} us/step ({n} steps): {numpy_step / cpp_step:.0f}x "
        "(target >= 100x)"
    )


if __name__ == "__main__":
    with recorded(__file__):
        main()
