"""Cost of the fixed-interval smoother of `quadcap replay` on a 4-minute synthetic PX4 log
(body rates at 250 Hz, 60,000 clock steps): the C++ replay with and without the backward
pass; the backward pass against its NumPy port (tests/reference_replay.py: `rts`), target >=
100x, the C++ side timed by the core itself (`smoothing_seconds`, the backward pass alone, as
the port) and, as an upper bound, as the cost of smoothing in the replay (the backward pass,
the records and the assessment at the smoothed estimate); the same with the core's baseline
x86-64 kernels (QUADCAP_CPU=baseline, in a process of its own), for CPUs without AVX2; and
`quadcap replay` end to end (read, align, the diagnosis with its three passes, write), target
<= 1 s, as a ratio to one causal pass read to write.

    python benchmarks/bench_smoother.py [--minutes 4] [--repeats 3] [--baseline-steps 1500]

The NumPy port runs only the first steps (the machine is shared).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from long_log import arguments, long_log  # first: puts tests/ on the path
from quadcap import _core, flightlog, replay, specs
from reference_loop import Reference
from reference_replay import baseline_replay, replay_reference, rts, write_result
from timing import best_of, recorded


def main() -> None:
    args = arguments()
    with tempfile.TemporaryDirectory() as tmp:
        config, p, ulg = long_log(args.minutes, Path(tmp))
        out = Path(tmp) / "replay.h5"
        flight = flightlog.align(flightlog.read_raw(ulg), config.log, config.airframe.f_max)
        spec = replay.build_spec(p, flight.dt)
        causal_spec = replay.build_spec(p, flight.dt)
        causal_spec.smooth = False
        _core.run_replay(spec, flight.x, flight.f)  # warm
        causal = best_of(lambda: _core.run_replay(causal_spec, flight.x, flight.f), args.repeats)
        backward = []

        def smoothed_run() -> None:
            backward.append(_core.run_replay(spec, flight.x, flight.f).smoothing_seconds)

        smoothed = best_of(smoothed_run, args.repeats)
        baseline = baseline_replay(
            p.config.text, flight.x, flight.f, flight.dt, Path(tmp), args.repeats
        )["smoothing_seconds"]

        def end_to_end(smooth: bool) -> None:
            """Read, align, assess and write one log, as `quadcap replay` does, with or
            without the backward pass (its Python layer chooses itself)."""
            out.unlink(missing_ok=True)
            f = flightlog.align(flightlog.read_raw(ulg), config.log, config.airframe.f_max)
            s = replay.build_spec(p, f.dt)
            s.smooth = smooth
            write_result(out, f, config, _core.run_replay(s, f.x, f.f, f.reference))

        end_to_end(True)  # warm: facet table cache, imports
        e2e_causal = best_of(lambda: end_to_end(False), args.repeats)[0]
        e2e_smooth = best_of(lambda: end_to_end(True), args.repeats)[0]

        def command() -> None:
            out.unlink(missing_ok=True)
            replay.write_results(replay.replay(ulg, p), out)

        e2e_tree = best_of(command, args.repeats)[0]

    steps = len(flight.time)
    n = min(args.baseline_steps, steps)
    x, f = flight.x[:n], flight.f[:n]
    ref_run = best_of(lambda: replay_reference(p, x, f, flight.dt), 1)[1]
    ref = Reference(config.airframe, p)
    q, r_d = specs.per_step_tuning(config, flight.dt)
    ref.qd = np.concatenate([np.zeros(4), q, r_d])
    xs = np.hstack([ref_run["x_hat"], ref_run["d_hat"]])
    u_c = f @ ref.bf.T
    drift = ref_run["drift"]
    numpy_step = (
        best_of(lambda: rts(ref, xs, ref_run["cov"], u_c, flight.dt, None, drift), args.repeats)[0]
        / n
    )
    stage_step = (smoothed[0] - causal[0]) / steps  # backward pass and smoothed assessment
    backward_step = min(backward) / steps

    print(f"log: {args.minutes:g} min, {steps} clock steps at {1 / flight.dt:.0f} Hz")
    print(
        f"C++ replay: causal {causal[0]:.3f} s, with smoothing {smoothed[0]:.3f} s "
        f"({smoothed[0] / causal[0]:.2f}x the causal run)"
    )
    print(
        f"smoother: backward pass C++ {backward_step * 1e6:.2f} us/step, NumPy port "
        f"{numpy_step * 1e6:.0f} us/step ({n} steps): {numpy_step / backward_step:.0f}x "
        f"(target >= 100x); baseline x86-64 kernels {baseline / steps * 1e6:.2f} us/step "
        f"({numpy_step / (baseline / steps):.0f}x)"
    )
    print(
        f"smoothing in the replay: C++ {stage_step * 1e6:.2f} us/step (backward pass, records "
        f"and the assessment at the smoothed estimate): {numpy_step / stage_step:.0f}x the "
        f"port of the backward pass alone"
    )
    print(
        f"one C++ pass, read to write: {e2e_smooth:.3f} s with smoothing, {e2e_causal:.3f} s "
        f"causal only: {e2e_smooth / e2e_causal:.2f}x"
    )
    print(
        f"end to end as quadcap replay runs it (hover model, thrust scales, one causal and two "
        f"smoothed passes, events, write): {e2e_tree:.3f} s (target <= 1 s), "
        f"{e2e_tree / e2e_causal:.2f}x the causal-only pass"
    )


if __name__ == "__main__":
    with recorded(__file__):
        main()
