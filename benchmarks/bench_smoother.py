"""Cost of the fixed-interval smoother of `quadcap replay` on a 4-minute synthetic PX4 log
(body rates at 250 Hz, 60,000 clock steps): the C++ replay with and without the backward
pass, the backward pass against its NumPy port (tests/reference_replay.py: `rts`), target
>= 100x, and `quadcap replay` end to end with smoothing, target <= 1 s, as a ratio to the
causal-only run.

    python benchmarks/bench_smoother.py [--minutes 4] [--repeats 3] [--baseline-steps 1500]

The NumPy port runs only the first steps (the machine is shared).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import best_of

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from quadcap import _core, flightlog, replay  # noqa: E402
from quadcap.config import parse_config  # noqa: E402
from quadcap.formats import replay as fmt  # noqa: E402
from quadcap.scenario import plan, simulate  # noqa: E402
from quadcap.schema import packaged_config, read_yaml  # noqa: E402
from reference_loop import Reference  # noqa: E402
from reference_replay import replay_reference, rts  # noqa: E402
from synthetic_log import LogPlan, write_log  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=4.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-steps", type=int, default=1500)
    args = ap.parse_args()

    data = read_yaml(packaged_config("px4-quadx"))
    data["sim"]["duration"] = args.minutes * 60
    data["faults"] = [{"rotor": 2, "step": {"at": 60.0, "to": 0.7}}]
    config = parse_config(data)
    run = simulate(config, seed=1)
    p = plan(config)
    with tempfile.TemporaryDirectory() as tmp:
        ulg, _ = write_log(run, LogPlan(seed=1), Path(tmp))
        out = Path(tmp) / "replay.h5"
        flight = flightlog.align(flightlog.read_raw(ulg), config.log, config.airframe.f_max)
        spec = replay.build_spec(p, flight.dt)
        causal_spec = replay.build_spec(p, flight.dt)
        causal_spec.smooth = False
        _core.run_replay(spec, flight.x, flight.f)  # warm
        causal = best_of(lambda: _core.run_replay(causal_spec, flight.x, flight.f), args.repeats)
        smoothed = best_of(lambda: _core.run_replay(spec, flight.x, flight.f), args.repeats)

        def end_to_end(smooth: bool) -> None:
            """Read, align, assess and write one log, as `quadcap replay` does, with or
            without the backward pass (its Python layer chooses itself)."""
            out.unlink(missing_ok=True)
            f = flightlog.align(flightlog.read_raw(ulg), config.log, config.airframe.f_max)
            s = replay.build_spec(p, f.dt)
            s.smooth = smooth
            write_arrays(out, f, config, _core.run_replay(s, f.x, f.f, f.reference))

        end_to_end(True)  # warm: facet table cache, imports
        e2e_causal = best_of(lambda: end_to_end(False), args.repeats)[0]
        e2e_smooth = best_of(lambda: end_to_end(True), args.repeats)[0]

        def command() -> None:
            out.unlink(missing_ok=True)
            replay.write_results(replay.replay(ulg, p), out)

        e2e_tree = best_of(command, args.repeats)[0]

    steps = len(flight.time)
    n = min(args.baseline_steps, steps)
    ref_run = replay_reference(p, flight.x[:n], flight.f[:n], flight.dt)
    ref = Reference(config.airframe, p)
    q, r_d = replay.per_step_tuning(config, flight.dt)
    ref.qd = np.concatenate([np.zeros(4), q, r_d])
    xs = np.hstack([ref_run["x_hat"], ref_run["d_hat"]])
    u_c = flight.f[:n] @ ref.bf.T
    t0 = time.perf_counter()
    rts(ref, xs, ref_run["cov"], u_c, flight.dt)
    numpy_step = (time.perf_counter() - t0) / n
    backward_step = (smoothed[0] - causal[0]) / steps  # backward pass and smoothed assessment

    print(f"log: {args.minutes:g} min, {steps} clock steps at {1 / flight.dt:.0f} Hz")
    print(
        f"C++ replay: causal {causal[0]:.3f} s, with smoothing {smoothed[0]:.3f} s "
        f"({smoothed[0] / causal[0]:.2f}x the causal run)"
    )
    print(
        f"smoother: C++ {backward_step * 1e6:.2f} us/step (backward pass and the smoothed "
        f"assessment), NumPy port of the backward pass {numpy_step * 1e6:.0f} us/step "
        f"({n} steps): {numpy_step / backward_step:.0f}x (target >= 100x)"
    )
    print(
        f"end to end (read, align, assess, write): {e2e_smooth:.3f} s with smoothing "
        f"(target <= 1 s), {e2e_causal:.3f} s causal only: {e2e_smooth / e2e_causal:.2f}x"
    )
    print(f"replay.replay + write_results as the tree has them: {e2e_tree:.3f} s")


def write_arrays(out: Path, flight, config, result) -> None:
    """The replay file of one C++ result (formats.replay), every series the result holds."""
    arrays = {
        fmt.MEASURED_X: flight.x,
        fmt.ESTIMATE_X: result.x_hat,
        fmt.ESTIMATE_D: result.d_hat,
        fmt.ESTIMATE_K: result.k_hat,
        fmt.ESTIMATE_K_STD: result.k_std,
        fmt.ESTIMATE_INNOVATION: result.innovation,
        fmt.ESTIMATE_INNOVATION_VARIANCE: result.innovation_variance,
        fmt.COMMAND_F: flight.f,
        fmt.P: result.capability,
        fmt.RHO_FIT: result.rho_fit,
        fmt.RHO_EXACT: result.rho_exact,
    }
    if len(result.capability_smooth):
        arrays.update(
            {
                fmt.SMOOTHED_X: result.x_smooth,
                fmt.SMOOTHED_D: result.d_smooth,
                fmt.SMOOTHED_K: result.k_smooth,
                fmt.SMOOTHED_K_STD: result.k_std_smooth,
                fmt.SMOOTHED_P: result.capability_smooth,
                fmt.SMOOTHED_RHO_FIT: result.rho_fit_smooth,
                fmt.SMOOTHED_RHO_EXACT: result.rho_exact_smooth,
            }
        )
    fmt.write(
        out,
        time=flight.time,
        arrays={k: np.asarray(v) for k, v in arrays.items()},
        command=flight.command,
        command_topic=flight.command_topic,
        identity=flight.identity,
        summary={},
        assessment={},
        rho_units="1",
        config_text=config.text,
    )


if __name__ == "__main__":
    main()
