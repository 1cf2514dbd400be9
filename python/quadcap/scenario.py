"""The real-time assessment of a simulated flight (docs/method.md §5 and 7).

Data flow: `Config` -> `plan` (facet table, rho_hat's surrogate and epsilon resolved once) ->
`_core.ScenarioSpec` (its actuation and assessment from `quadcap.specs`) -> the C++ 1 kHz loop
(`_core.ScenarioRun`, GIL released), a stretch of steps at a time -> arrays -> summary and
`formats.simulation`, each stretch appended to the file as it comes.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcap import _core, diagnosis, epsilon, fitting, interrupt, recovery
from quadcap.config import (
    DEFAULT_K_RANGE,
    SURROGATE,
    Config,
    Fault,
    default_steps,
    measure_units,
)
from quadcap.controller import lqr_gain, weights_or_default
from quadcap.formats import epsilon as epsilon_format
from quadcap.formats import fit as fit_format
from quadcap.formats import simulation as simulation_format
from quadcap.schema import SEED_LIMIT, ConfigError, draw_seed
from quadcap.specs import (
    MAX_ROTORS,
    MIN_LOOP_ROTORS,
    Plan,
    Surrogate,
    actuation,
    assessment_settings,
    exact_margin_table,
    hover_controller,
)

# k_hat tracking is scored from this long after the fault onset (the filter's settling time).
RMS_SETTLE = 0.5  # s
ALTITUDE_ALARM = 1.0  # m, the altitude error the summary times
TRANSIENT_HOLD = 0.1  # s: P above 0 this long ends the initial transient
ISOLATION_WINDOW = 0.5  # s, the run's last stretch that names the faulty rotors
ISOLATION_Z = 3.0  # d_hat may differ from an explanation by this many of its standard deviations
# Steps a run streaming to its file holds in memory at a time (about 0.4 kB each).
CHUNK_STEPS = 16384


__all__ = ["Plan", "Surrogate", "exact_margin_table"]  # from quadcap.specs, used through here


def resolve_fit(config: Config, table: Any) -> Surrogate:
    """rho_hat's surrogate: the config's or a fit-rho file's, else one built from `table`."""
    rf, af, a = config.assessment.rho_fit, config.airframe, config.assessment
    if rf.file is not None:
        assert rf.family is not None
        stored = fit_format.read_fit(rf.file, rf.family, "assessment.rho_fit.file", af.rotor_count)
        their = stored.settings.get("measure")
        if their is not None and str(their) != a.measure:
            raise ConfigError(
                f"assessment.rho_fit.file: {rf.file} fits the {their} measure, "
                f"the assessment uses {a.measure}"
            )
        if (
            a.measure == "recovery"
            and "horizon_s" in stored.settings
            and not (
                np.isclose(stored.settings["horizon_s"], a.horizon)
                and int(stored.settings["steps"]) == a.steps
            )
        ):
            raise ConfigError(
                f"assessment.rho_fit.file: {rf.file} was fitted for T = "
                f"{stored.settings['horizon_s']}, N = {stored.settings['steps']}; the "
                f"assessment uses T = {a.horizon}, N = {a.steps}"
            )
        return Surrogate(rf.family, stored.coefficients, stored.grid, str(rf.file))
    if rf.family is not None:
        assert rf.coefficients is not None
        return Surrogate(rf.family, rf.coefficients, None, "config")
    levels = fitting.default_grid_levels(af.rotor_count)
    what = f"rho_hat's multilinear surrogate ({levels}^{af.rotor_count} points)"
    grid, values = fitting.multilinear_surrogate(
        # max(margin, 0) from the table's pruned pieces: the clipped surrogate's values, several
        # times faster than the full margin (octocopter, N = 4: 0.9 s instead of 3.9 s)
        lambda k: recovery.clipped_margins(table, k, a.steps, what),
        af.rotor_count,
        DEFAULT_K_RANGE,
        levels,
        clip=True,
    )
    return Surrogate(
        SURROGATE,
        values.ravel(),
        grid,
        f"built at start ({levels}^"
        f"{af.rotor_count} grid over [{DEFAULT_K_RANGE[0]}, {DEFAULT_K_RANGE[1]}])",
    )


def resolve_epsilon(config: Config) -> tuple[float, str]:
    a = config.assessment
    if a.epsilon is not None:
        return a.epsilon, "config"
    if a.epsilon_file is not None:
        key, path = "assessment.epsilon_file", a.epsilon_file
        info = epsilon_format.read_result(path, key)
        if info.get("controller") != config.controller.type:
            raise ConfigError(
                f"{key}: {path} measured the {info.get('controller')} "
                f"controller, the scenario uses {config.controller.type}"
            )
        if info.get("airframe") != config.airframe.name:
            raise ConfigError(
                f"{key}: {path} measured airframe {info.get('airframe')!r}, "
                f"the scenario flies {config.airframe.name!r}"
            )
        value = float(info["epsilon"])
        if not 0.0 < value <= 1.0:
            raise ConfigError(f"{key}: {path} has epsilon = {value}, which cannot scale P")
        return value, str(path)
    t = a.trials
    run = epsilon.measure_epsilon(config, t.trials, t.seed, name="assessment.epsilon_trials.trials")
    value = run.summary["epsilon"]
    if not value > 0.0:
        raise ConfigError("assessment.epsilon: measured 0 (no trial recovered); give a value")
    return value, f"measured ({t.trials} trials, seed {t.seed})"


def plan(config: Config) -> Plan:
    """Resolves what a run needs beyond the config, once: the facet table of the exact margin,
    files read, the surrogate built, epsilon."""
    m = config.airframe.rotor_count
    if not MIN_LOOP_ROTORS <= m <= MAX_ROTORS:
        raise ConfigError(
            f"airframe.rotors: the scenario needs {MIN_LOOP_ROTORS} to {MAX_ROTORS} rotors, got {m}"
        )
    if config.assessment.rho_fit.family in (None, SURROGATE) and m > _core.MULTILINEAR_MAX_ROTORS:
        raise ConfigError(
            f"assessment.rho_fit: the multilinear surrogate on k takes at most "
            f"{_core.MULTILINEAR_MAX_ROTORS} rotors, the airframe has {m}; give a family of tau "
            f"({', '.join(fitting.PAPER_FAMILIES)}) with its coefficients"
        )
    # Every enumeration the run needs is estimated before any is built, so that one too large
    # for memory or time is refused before any other work: the trials' rho_T when epsilon is
    # measured, then the table (which is built here).
    a = config.assessment
    if a.epsilon is None and a.epsilon_file is None and a.trials.rho is None:
        t = a.trials
        recovery.check_enumeration(
            recovery.recovery_system(config.airframe),
            t.horizon,
            t.steps,
            False,
            "assessment.epsilon_trials.steps",
        )
    table = exact_margin_table(config)
    value, source = resolve_epsilon(config)
    return Plan(config, resolve_fit(config, table), value, source, table)


# ---------------------------------------------------------------- C++ objects


def health_schedules(faults: tuple[Fault, ...], rotors: int) -> list[Fault]:
    by_rotor = {f.rotor: f for f in faults}
    return [by_rotor.get(i, Fault(i, (0.0,), (1.0,))) for i in range(1, rotors + 1)]


def build_spec(p: Plan) -> Any:
    c = p.config
    af, ctl, sim = c.airframe, c.controller, c.sim
    spec = _core.ScenarioSpec()
    spec.actuation = actuation(af)
    gain = None
    if ctl.type == "lqr":
        w = weights_or_default(af, ctl.lqr)
        gain = lqr_gain(af, w.q, w.r)
    spec.controller = hover_controller(ctl.type, ctl.gains, gain, ctl.h_ref, ctl.psi_ref)
    spec.dt, spec.duration = sim.dt, sim.duration
    spec.initial_state = sim.initial_state
    spec.process_density = c.truth_noise.process_density
    spec.measurement_variance = c.truth_noise.measurement_variance
    spec.assessment = assessment_settings(p, sim.dt)
    spec.faults = [
        _core.HealthSchedule(list(f.times), list(f.health))
        for f in health_schedules(c.faults, af.rotor_count)
    ]
    spec.attitude_limit, spec.ground = sim.attitude_limit, sim.ground
    return spec


# ---------------------------------------------------------------- run and summary


@dataclass
class Run:
    """One simulated scenario: the plan, the seed used, the summary, and the C++ result arrays
    (None when the run streamed to a file instead)."""

    plan: Plan
    seed: int
    result: Any  # _core.ScenarioResult or None
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def config(self) -> Config:
        return self.plan.config


def check_seed(seed: Any, option: str = "seed") -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"{option}: expected a whole number, got {seed!r}")
    if not 0 <= seed < SEED_LIMIT:
        raise ConfigError(f"{option}: expected 0 <= seed < 2**63, got {seed}")
    return int(seed)


def simulate(
    config: Config | Plan,
    seed: int | None = None,
    *,
    noise: tuple[np.ndarray, np.ndarray] | None = None,
    profile: bool = False,
    progress: Callable[[int], None] | None = None,
    output: str | Path | None = None,
) -> Run:
    """Runs a scenario. The seed is, in order: the argument, the config's `sim.seed`, a fresh
    random one. `noise` = (process, measurement) replaces the drawn noise (steps x 4 increments
    on p, q, r, v_h; steps x 8 measurement errors). progress(n) is called as steps finish.

    With `output`, the run streams to that results file CHUNK_STEPS steps at a time, so memory
    does not grow with the duration, and `Run.result` is None; without, `Run.result` holds
    every step. The numbers are the same either way."""
    if output is not None:
        c = config.config if isinstance(config, Plan) else config
        simulation_format.check_space(output, c.sim.steps, c.airframe.rotor_count)
    p = config if isinstance(config, Plan) else plan(config)
    c = p.config
    if seed is None:
        seed = c.sim.seed if c.sim.seed is not None else draw_seed()
    seed = check_seed(seed)
    process, measurement = (
        (None, None) if noise is None else (np.ascontiguousarray(a, dtype=float) for a in noise)
    )
    loop = _core.ScenarioRun(build_spec(p), seed, process, measurement, profile)
    summary = Summary(p, seed)
    if output is None:
        result = interrupt.call(loop.advance, loop.steps, progress=progress)
        summary.add(result)
        return Run(p, seed, result, summary.result())
    with file_for(p, seed, output) as writer:
        while not loop.done:
            chunk = interrupt.call(loop.advance, CHUNK_STEPS, progress=progress)
            writer.append(chunk)
            summary.add(chunk)
        run = Run(p, seed, None, summary.result())
        writer.finish(run.summary)
    return run


class Summary:
    """The run's summary, built a stretch of steps at a time: fault onset, first P = 0 at or
    after it, first altitude error > 1 m, the lead time between them, the RMS error of k_hat
    per rotor from onset + 0.5 s to the P = 0 time (or to the end of the run if P never
    reaches 0 or reaches it sooner), the crash time, and the faulty rotors: the sparsest sets
    of rotors that explain the mean d_hat of the run's last ISOLATION_WINDOW to within
    ISOLATION_Z of its scatter there (diagnosis.sparsest_explanations; more than one set: the
    data cannot tell them apart)."""

    def __init__(self, p: Plan, seed: int) -> None:
        self.plan, self.seed = p, seed
        self.onset = p.config.onset
        self.p_zero: float | None = None
        # The initial transient: P = 0 from t = 0 (the initial state's error, e.g. the default
        # 0.5 rad tilt) until it first rises above 0. None: undecided yet (no row seen, or P
        # still 0 since the start); False: P > 0 at the start; else its end.
        self.transient: float | bool | None = None
        self.rise: float | None = None  # P rose above 0 here and has stayed above since
        self.alt_time: float | None = None
        self.squares = np.zeros(p.config.airframe.rotor_count)  # squared k_hat errors, window
        self.count = 0
        self.last: Any = None  # the latest stretch: its end time and the run's crash
        self.last_time: float | None = None  # the end of the stretches seen
        self.tail: tuple[np.ndarray, ...] = ()  # (time, d_hat, f_c) of the last window

    def window_end(self) -> float | None:
        """The P = 0 time when it ends the k_hat RMS window (None: the run's end does)."""
        p_zero, onset = self.p_zero, self.onset
        settled = onset is not None and p_zero is not None and p_zero > onset + RMS_SETTLE
        return p_zero if settled else None

    def add(self, r: Any) -> None:
        time = np.asarray(r.time)
        if not time.size:
            return
        self.last = r
        c, onset = self.plan.config, self.onset
        latest = (time, np.asarray(r.d_hat), np.asarray(r.f_c))
        tail = (
            [np.concatenate(pair) for pair in zip(self.tail, latest, strict=True)]
            if self.tail
            else latest
        )
        keep = tail[0] >= time[-1] - ISOLATION_WINDOW
        self.tail = tuple(a[keep] for a in tail)
        capability = np.asarray(r.capability)
        if self.transient is None:
            if self.last_time is None and capability[0] > 0.0:
                self.transient = False
            else:
                self._find_transient_end(time, capability)
        self.last_time = float(time[-1])
        if self.p_zero is None and self.transient is not None:
            start = max(onset if onset is not None else 0.0, float(self.transient))
            self.p_zero = first_time(time, (time >= start) & (capability <= 0.0))
        if self.alt_time is None:
            alt_err = np.abs(np.asarray(r.x)[:, 3] - c.controller.h_ref)
            self.alt_time = first_time(time, alt_err > ALTITUDE_ALARM)
        if onset is None:
            return
        sel = time >= onset + RMS_SETTLE
        end = self.window_end()
        if end is not None:
            sel &= time <= end
        err = np.asarray(r.k_hat)[sel] - np.asarray(r.k)[sel]
        self.squares += np.sum(err**2, axis=0)
        self.count += int(sel.sum())

    def result(self) -> dict[str, Any]:
        c, onset, p_zero, r = self.plan.config, self.onset, self.p_zero, self.last
        lead = None if p_zero is None or self.alt_time is None else self.alt_time - p_zero
        rms: list[float] | None = None
        window = None
        if onset is not None and self.count:
            end = self.window_end()
            rms = [float(v) for v in np.sqrt(self.squares / self.count)]
            window = [onset + RMS_SETTLE, float(r.time[-1]) if end is None else end]
        return {
            "seed": self.seed,
            "airframe": c.airframe.name,
            "duration": float(r.time[-1] + c.sim.dt),
            "epsilon": self.plan.epsilon,
            "epsilon_source": self.plan.epsilon_source,
            "fault_onset": onset,
            "p_zero_time": p_zero,
            "initial_transient": self.initial_transient(),
            "rho_T": self.rho_settings(),
            "altitude_error_time": self.alt_time,
            "lead_time": lead,
            "k_hat_rms": rms,
            "k_hat_rms_window": window,
            "crash_time": None if math.isnan(r.crash_time) else float(r.crash_time),
            "crash_reason": r.crash_reason or None,
            "faulty_rotors": self.faulty_rotors(),
        }

    def _find_transient_end(self, time: np.ndarray, capability: np.ndarray) -> None:
        """The initial transient ends when P rises above 0 and stays there TRANSIENT_HOLD s
        (P flickers about 0 as the error crosses the ball's edge); `rise` carries a rise over
        from one stretch to the next."""
        above = capability > 0.0
        i, n = 0, len(above)
        while i < n:
            if self.rise is None:
                ups = np.flatnonzero(above[i:])
                if not ups.size:
                    return
                i += int(ups[0])
                self.rise = float(time[i])
            downs = np.flatnonzero(~above[i:])
            if not downs.size:
                if time[-1] - self.rise >= TRANSIENT_HOLD:
                    self.transient = self.rise
                return
            k = i + int(downs[0])
            if time[k] - self.rise >= TRANSIENT_HOLD:
                self.transient = self.rise
                return
            self.rise, i = None, k

    def initial_transient(self) -> dict[str, Any] | None:
        """P = 0 from the start (the initial state's error): its end (None: it lasted the whole
        run) and whether the fault came during it; None when P > 0 at the start."""
        if self.transient is False or self.last is None:
            return None
        end = self.rise if self.transient is None else float(self.transient)
        onset = self.onset
        return {
            "p_zero_until": end,
            "fault_during": onset is not None and (end is None or onset < end),
        }

    def rho_settings(self) -> dict[str, Any]:
        """Which rho_hat the run used: the measure, and T and N of rho_T (N from the config,
        or the default for the rotor count)."""
        c = self.plan.config
        a = c.assessment
        if a.measure == "acai":
            return {"measure": "acai"}
        default = default_steps(c.airframe.rotor_count)
        return {"measure": "recovery", "T": a.horizon, "N": a.steps, "N_default": default}

    def faulty_rotors(self) -> list[list[int]]:
        """The sparsest explanations of the last window's d_hat, 1-based ([[]]: healthy)."""
        _, d_hat, f_c = self.tail
        return diagnosis.faulty_rotors(self.plan.config.airframe.B_f, d_hat, f_c, ISOLATION_Z)


def first_time(time: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(time[idx[0]]) if idx.size else None


def format_summary(summary: dict[str, Any]) -> str:
    def t(v: float | None) -> str:
        return "never" if v is None else f"{v:.3f} s"

    rms = summary["k_hat_rms"]
    if rms is None:
        rms_text = "no fault" if summary["fault_onset"] is None else "n/a (run too short)"
    else:
        w = summary["k_hat_rms_window"]
        rms_text = ", ".join(f"k{i + 1} {v:.4f}" for i, v in enumerate(rms))
        rms_text += f"  (t in [{w[0]:.3f}, {w[1]:.3f}] s)"
    crash = t(summary["crash_time"])
    if summary["crash_reason"]:
        crash += f" ({summary['crash_reason']})"
    lead = summary["lead_time"]
    sets = summary["faulty_rotors"]
    if not sets:
        faulty = "none of up to four rotors explains d_hat"
    elif sets == [[]]:
        faulty = "none"
    else:
        faulty = " or ".join("+".join(map(str, s)) for s in sets)
        if len(sets) > 1:
            faulty += " (the data cannot tell these apart)"
    lines = [
        f"{summary['airframe']}: {summary['duration']:.3f} s simulated, seed {summary['seed']}",
        f"  rho_hat                 {_rho_text(summary.get('rho_T'))}",
        f"  epsilon                 {summary['epsilon']:.4f} ({summary['epsilon_source']})",
        f"  fault onset             {t(summary['fault_onset'])}",
        *_p_zero_lines(summary, t),
        f"  altitude error > 1 m    {t(summary['altitude_error_time'])}",
        f"  lead time               {'n/a' if lead is None else f'{lead:.3f} s'}",
        f"  k_hat RMS error         {rms_text}",
        f"  crash                   {crash}",
        f"  faulty rotors at end    {faulty}",
    ]
    return "\n".join(lines)


def _rho_text(rho: dict[str, Any] | None) -> str:
    if rho is None:
        return "n/a"
    if rho["measure"] == "acai":
        return "ACAI (exact, from the facet table)"
    how = (
        "the default for this rotor count"
        if rho["N"] == rho["N_default"]
        else f"assessment.N; the default here is {rho['N_default']}"
    )
    return f"rho_T, T = {rho['T']:g} s, N = {rho['N']} ({how})"


def _p_zero_lines(summary: dict[str, Any], t: Callable[[float | None], str]) -> list[str]:
    """P = 0 in the initial transient (the initial state's error) apart from P = 0 after the
    fault, saying which is which."""
    lines = []
    transient = summary.get("initial_transient")
    if transient is not None:
        end = transient["p_zero_until"]
        until = "the end of the run" if end is None else f"{end:.3f} s"
        note = "the fault came during it" if transient["fault_during"] else "before any fault"
        lines.append(
            f"  P = 0 at the start      until {until} (initial transient from "
            f"sim.initial_state, {note})"
        )
    p_zero = summary["p_zero_time"]
    after = "after the initial transient" if transient is not None else ""
    if summary["fault_onset"] is None:
        what = "no fault" + (f"; {after}" if after else "")
    else:
        what = "after the fault onset" + (f" and {after}" if after else "")
    lines.append(f"  P first reaches 0       {t(p_zero)} ({what})")
    return lines


def assessment_attrs(p: Plan) -> dict[str, Any]:
    """What the results file records about how rho_hat and P were formed."""
    c = p.config
    attrs: dict[str, Any] = {
        "measure": c.assessment.measure,
        "epsilon": p.epsilon,
        "epsilon_source": p.epsilon_source,
        "controller": c.controller.type,
        "capability_from": c.assessment.capability_from,
        "fit_family": p.fit.family,
        "fit_source": p.fit.source,
    }
    if p.fit.grid is None:
        attrs["fit_coefficients"] = p.fit.coefficients
    else:
        attrs["fit_grid"] = p.fit.grid
    return attrs


@contextlib.contextmanager
def file_for(p: Plan, seed: int, path: str | Path) -> Iterator[simulation_format.Writer]:
    """The results file of a run of plan `p` (quadcap.formats.simulation), written atomically."""
    c = p.config
    with simulation_format.create(
        path,
        rotors=c.airframe.rotor_count,
        steps=c.sim.steps,
        assessment=assessment_attrs(p),
        rho_units=measure_units(c.assessment.measure),
        config_text=c.text,
        seed=seed,
    ) as writer:
        yield writer


def write_flight_log(run: Run, path: str | Path, results: str | Path | None = None) -> Path:
    """The simulated flight as a PX4 ULog file (quadcap.formats.ulog), from the run in memory
    or, when it streamed, from its results file; the logged values' noise is drawn from the
    run's seed. Written atomically."""
    from quadcap.formats import ulog
    from quadcap.formats.hdf5 import atomic_path

    if run.result is not None:
        r = run.result
        time, x, f_c = np.asarray(r.time), np.asarray(r.x), np.asarray(r.f_c)
    else:
        if results is None:
            raise ValueError("write_flight_log: the run streamed to a file; pass it as results")
        stored = simulation_format.read(results)
        time = stored.time
        x = stored.arrays[simulation_format.TRUTH_X]
        f_c = stored.arrays[simulation_format.COMMAND_F]
    path = Path(path)
    with atomic_path(path) as tmp:
        ulog.write_flight(tmp, time, x, f_c, run.config, run.seed)
    return path


def write_results(run: Run, path: str | Path) -> None:
    """The results file of a run held in memory (`simulate` without `output`)."""
    if run.result is None:
        raise ValueError("write_results: this run streamed to its file already")
    with file_for(run.plan, run.seed, path) as writer:
        writer.append(run.result)
        writer.finish(run.summary)
