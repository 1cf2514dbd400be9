"""The C++ specs from validated config dataclasses, one builder per concept: the airframe's
actuation (`_core.Actuation`), the hover controller a simulation and epsilon's trials share
(`_core.ControllerSpec`), the estimator's per-step tuning (`_core.EkfTuning`), rho_hat's
surrogate (`_core.RhoFit`) and the assessment settings a simulation and a replay share
(`_core.AssessmentSettings`), with the per-state scales of a replay's P (`capability_scale`).
`Plan` carries what they need beyond the config, computed once.

Data flow: `Config` -> `scenario.plan` -> `Plan` -> these builders -> `_core.ScenarioSpec`
(scenario), `_core.ReplaySpec` (replay), `_core.EpsilonSpec` (epsilon).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import linprog

from quadcap import _core, recovery
from quadcap.airframe import STATES, Airframe
from quadcap.config import MAX_ROTORS, Config

__all__ = ["MAX_ROTORS", "MIN_LOOP_ROTORS", "Plan", "Surrogate"]

# States a replay's P leaves to the autopilot's guidance (docs/method.md §9.4): heading and
# height, pure integrals in the hover model. Its recovery region is taken with them free.
GUIDANCE_STATES = (2, 3)  # psi, h

MIN_LOOP_ROTORS = 4  # a closed loop allocates thrust, roll, pitch and yaw: B_f of rank 4


@dataclass(frozen=True)
class Surrogate:
    """rho_hat's fitted surrogate as the loop evaluates it."""

    family: str
    coefficients: np.ndarray  # multilinear: node values, row-major, rotor 1 slowest
    grid: np.ndarray | None  # multilinear: node coordinates of every axis
    source: str  # "config", a fit-rho file, or "built at start"


@dataclass(frozen=True)
class Plan:
    """A scenario ready to run: the config with what a run needs beyond it resolved once, the
    facet table of the exact margin, rho_hat's surrogate and epsilon."""

    config: Config
    fit: Surrogate
    epsilon: float
    epsilon_source: str
    margin: Any  # _core.FacetTable of the configured measure (docs/method.md §4.4)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled (for a Dask worker) without the facet table, a C++ object: the worker builds
        it on loading, once per process."""
        return (_plan_on_worker, (self.config, self.fit, self.epsilon, self.epsilon_source))


def exact_margin_table(config: Config) -> Any:
    """The facet table of the configured measure (docs/method.md §4.4), cached per process
    (`scenario.plan` looks it up once for a run)."""
    a = config.assessment
    return recovery.facet_table(config.airframe, a.measure, a.horizon, a.steps)


def _plan_on_worker(config: Config, fit: Surrogate, epsilon: float, source: str) -> Plan:
    return Plan(config, fit, epsilon, source, exact_margin_table(config))


def rigid_body(airframe: Airframe) -> Any:
    body = _core.RigidBody()
    body.mass, body.gravity, body.inertia = airframe.mass, airframe.gravity, airframe.inertia
    return body


def actuation(airframe: Airframe) -> Any:
    """The airframe's rigid body, B_f and thrust bounds as every C++ loop takes them."""
    out = _core.Actuation()
    out.body = rigid_body(airframe)
    out.B_f, out.f_min, out.f_max = airframe.B_f, airframe.f_min, airframe.f_max
    return out


def hover_controller(
    law: str, gains: np.ndarray, lqr_gain: np.ndarray | None, h_ref: float, psi_ref: float
) -> Any:
    """The hover controller as a scenario and epsilon's trials take it: `law` pd or lqr, the
    PD gains (4 x 2, [kp, kd] per channel [T, L, M, N]), the LQR's K (4 x 8; None: zeros, for
    the PD) and the hover reference (h m, psi rad)."""
    out = _core.ControllerSpec()
    out.type = getattr(_core.ControllerType, law)
    pd = _core.PdGains()
    pd.kp, pd.kd = gains[:, 0], gains[:, 1]
    out.gains = pd
    if lqr_gain is not None:
        out.lqr_gain = lqr_gain
    ref = _core.HoverReference()
    ref.h, ref.psi = h_ref, psi_ref
    out.reference = ref
    return out


def per_step_tuning(config: Config, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R_d) as per-step variances at the filter's step dt: spectral densities times dt;
    per-step values (given for the scenario's sim.dt) rescaled to the same density."""
    est = config.estimator
    scale = dt if est.tuning == "spectral" else dt / config.sim.dt
    return est.q * scale, est.r_d * scale


def ekf_tuning(config: Config, dt: float) -> Any:
    """The filter's tuning at step dt (per_step_tuning), R and P0 as configured."""
    tuning = _core.EkfTuning()
    tuning.process, tuning.fault = per_step_tuning(config, dt)
    tuning.measurement, tuning.initial = config.estimator.r, config.estimator.p0
    return tuning


def core_fit(fit: Surrogate) -> Any:
    """rho_hat's surrogate as the C++ loops take it."""
    out = _core.RhoFit()
    out.family = getattr(_core.FitFamily, fit.family)
    if fit.grid is not None:
        out.grid = list(fit.grid)
        out.values = list(fit.coefficients)
    else:
        coefficients = np.zeros(6)
        coefficients[: len(fit.coefficients)] = fit.coefficients
        out.coefficients = coefficients
    return out


@functools.lru_cache(maxsize=8)
def recovery_reach(airframe: Airframe, horizon: float, steps: int) -> np.ndarray:
    """Per state, how far from hover along that state's axis the healthy rotors can start and
    still be back at level hover in T = horizon (N = steps zero-order-hold steps, the
    discretisation of rho_T, docs/method.md §4.3) at any heading and height: the least t >= 0
    of +t e_i and -t e_i on the edge of that recovery region, one linear programme each over the
    N m thrusts. +inf for GUIDANCE_STATES (free) and for an axis the region does not bound; NaN
    when the healthy rotors cannot hold hover at all."""
    a, b, bf, f_min, f_max, hover = recovery.recovery_system(airframe)
    n, m = a.shape[0], bf.shape[1]
    block = np.zeros((n + 4, n + 4))
    block[:n, :n], block[:n, n:] = a, b
    step = scipy.linalg.expm(block * (horizon / steps))
    ad_inv, bd = np.linalg.inv(step[:n, :n]), step[:n, n:]
    # x0 = -sum_k Ad^-(k+1) Bd (B_f f_k - G) reaches x_N = 0 (§4.3); rows of the free states
    # dropped (each is an integral, mapped onto itself by Ad^-N).
    maps = [-np.linalg.matrix_power(ad_inv, k + 1) @ bd for k in range(steps)]
    rows = [i for i in range(n) if i not in GUIDANCE_STATES]
    reach_of_f = np.hstack([mk @ bf for mk in maps])[rows]
    offset = np.sum([mk @ hover for mk in maps], axis=0)[rows]
    bounds = [(lo, hi) for _ in range(steps) for lo, hi in zip(f_min, f_max, strict=True)]
    cost = np.zeros(steps * m + 1)
    cost[-1] = -1.0  # maximise t
    out = np.full(n, np.inf)
    for i in rows:
        reach = []
        for sign in (1.0, -1.0):
            axis = np.zeros((len(rows), 1))
            axis[rows.index(i)] = sign
            lp = linprog(
                cost, A_eq=np.hstack([reach_of_f, -axis]), b_eq=offset,
                bounds=[*bounds, (0.0, None)], method="highs",
            )  # fmt: skip
            reach.append(lp.x[-1] if lp.status == 0 else np.inf if lp.status == 3 else np.nan)
        out[i] = min(reach)
    out.flags.writeable = False  # cached: shared by every call
    return out


def capability_scale(plan: Plan) -> np.ndarray:
    """The per-state scales of a replay's P (docs/method.md §9.4), `AssessmentSettings.
    state_scale`: each state's reach in the healthy recovery region with heading and height free
    (recovery_reach) over the healthy rho_T, so that ||e ./ s|| is in rho's units and the healthy
    ball of radius rho_T meets that region's edge on every state's axis. Heading and height are
    left out (+inf). Ones (the paper's raw-state norm) where P's margin is not rho_T (measure
    acai) or the healthy rotors hold no ball."""
    a = plan.config.assessment
    ones = np.ones(len(STATES))
    if a.measure != "recovery":
        return ones
    rho = float(plan.margin.margin(np.ones(plan.config.airframe.rotor_count)))
    reach = recovery_reach(plan.config.airframe, a.horizon, a.steps)
    if not rho > 0.0 or np.isnan(reach).any():
        return ones
    return reach / rho


def assessment_settings(plan: Plan, dt: float, state_scale: np.ndarray | None = None) -> Any:
    """The assessment a run at filter step dt makes: the estimator's tuning at dt, the health
    fit's guard and tie-break, rho_hat's surrogate, epsilon, P's rho_hat, the facet table and
    the per-state scales of P's distance (None: ones, the paper's norm, as a simulation takes
    it; a replay gives capability_scale)."""
    c = plan.config
    out = _core.AssessmentSettings()
    out.ekf = ekf_tuning(c, dt)
    out.guard_fraction, out.tie_break = c.estimator.guard, c.estimator.tie_break
    out.fit = core_fit(plan.fit)
    out.epsilon = plan.epsilon
    out.capability_from_exact = c.assessment.capability_from == "exact"
    out.margin = plan.margin  # evaluated from certified candidate rows each step
    if state_scale is not None:
        out.state_scale = state_scale
    return out
