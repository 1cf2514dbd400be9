"""Configs: every section declared as a `schema.Table` and parsed into a frozen dataclass.

An airframe (or ``airframe: {preset: NAME}``) is a complete config: every other section and key
takes the default declared here (the paper's values where it has them, docs/method.md §7).
`quadcap config reference` prints the table of every key, generated from these declarations;
docs/config.md is that output, checked in CI.

Data flow: YAML -> `read_yaml` -> `parse_config` -> `Config` (dataclasses) -> the runs.
"""

from __future__ import annotations

import copy
import math
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadcap import _core
from quadcap.airframe import CHANNELS, STATES, Airframe, Rotor
from quadcap.schema import (
    CONFIG_SUFFIX,
    REQUIRED,
    SEED_LIMIT,
    ConfigError,
    Derived,
    Key,
    Table,
    Values,
    check_list,
    check_number,
    describe,
    find_config,
    key_name,
    packaged_config,
    packaged_configs,
    plain,
    read_yaml,
    reference,
    resolve_path,
)
from quadcap.variants import (
    FAULT_SHAPES,
    THRUST_MODELS,
    renamed_thrust_model,
    thrust_doc,
    thrust_keys,
    thrust_parameters,
)

# ---------------------------------------------------------------- defaults (one home)

DEFAULT_HORIZON = 0.8  # s: T of rho_T, the horizon of the paper's epsilon check (section 6.2)
DEFAULT_STEPS = 8  # N of rho_T: a power of two (nested refinements), within 1.5 % of N = 16
# The default N by rotor count (up to m rotors: N), so that the hover model's facet table
# builds within about 10 s on a 2-core machine; its cost grows about as N^6.5 for six rotors
# and N^7.5 for eight (docs/config.md, "What N costs").
STEPS_BY_ROTORS = ((6, DEFAULT_STEPS), (8, 4), (12, 3), (16, 2))
STEPS_DEFAULT_TEXT = "8 up to 6 rotors, 4 for 7-8, 3 for 9-12, 2 for 13-16"
MAX_HORIZON = 60.0  # s: the longest T of rho_T and of an epsilon trial
MAX_ZOH_STEPS = 64  # the most zero-order-hold steps N of rho_T (beyond, hours even with pruning)
MEASURES = ("recovery", "acai")


def default_steps(rotors: int) -> int:
    """The default N of rho_T for an airframe of `rotors` rotors (STEPS_BY_ROTORS)."""
    return next((n for most, n in STEPS_BY_ROTORS if rotors <= most), STEPS_BY_ROTORS[-1][1])


def measure_units(measure: str) -> str:
    """The units of rho for a measure: rho_T is a state-space norm, ACAI lives in u-space."""
    return (
        "N and N m (virtual-control space, ACAI)"
        if measure == "acai"
        else "state-space norm (rad, m, rad/s, m/s)"
    )


CONTROLLERS = ("pd", "lqr")
# Fit families of rho_hat(tau) (paper eqs. 24-25, table 2) and their coefficient names.
FIT_COEFFICIENTS = {
    "quadratic": ("a", "b", "c"),
    "double_exponential": ("a", "b", "c", "d"),
    "fourier2": ("a0", "a1", "b1", "a2", "b2", "w"),
}
SURROGATE = "multilinear"  # on k, from a fit-rho file or built at the start of a run
SURROGATES = (*FIT_COEFFICIENTS, SURROGATE)
DEFAULT_K_RANGE = (0.6, 1.0)  # health box of the fits: hover needs every paper rotor > 0.627
DEFAULT_SAMPLES = 300  # damage cases of a fit (the paper's table 2)
DEFAULT_FOLDS = 5  # cross-validation folds of a fit
# The longest run a config may ask for: a step writes about 0.3 kB of results (1.5 GB at the
# limit); `quadcap simulate` holds only a stretch of them in memory (scenario.CHUNK_STEPS).
MAX_STEPS = 5_000_000
# Lost-thrust density per rotor behind the default R_d (docs/method.md §5.1), N^2/s.
LOST_THRUST_DENSITY = 0.1
# Paper table 3 (docs/method.md §7).
PAPER_GAINS = {"thrust": (10.0, 8.0), "roll": (5.0, 0.8), "pitch": (2.0, 0.8), "yaw": (2.0, 0.4)}
PAPER_INITIAL_STATE = {"phi": 0.5, "theta": 0.5, "psi": 5.5053, "h": 10.0}

# ---------------------------------------------------------------- airframe

_DU = {
    "mass": 1.535,
    "gravity": 9.80,
    "inertia": [0.0411, 0.0478, 0.0599],
    "rotor_defaults": {"arm": 0.275, "k_mu": 0.1, "f_min": 0.0, "f_max": 6.125},
}


def _ring(count: int, spins: str, start: float = 0.0) -> list[dict[str, Any]]:
    """`count` rotors evenly spaced from `start` deg, spins as a string of P (+1) and N (-1)."""
    return [
        {"angle": start + i * 360.0 / count, "spin": 1 if s == "P" else -1}
        for i, s in enumerate(spins)
    ]


PRESETS: dict[str, dict[str, Any]] = {
    # The paper's quadrotor (Liu et al., CCC 2014): "+" layout, k_mu = 1.
    "paper": {
        "name": "paper-quadrotor",
        "mass": 1.535,
        "gravity": 9.8,
        "inertia": [0.0411, 0.0478, 0.0599],
        "rotor_defaults": {"arm": 0.28, "k_mu": 1.0, "f_min": 0.0, "f_max": 6.0},
        "rotors": _ring(4, "NPNP"),
    },
    # The rest share the Du hexacopter's mass, inertia and rotors (docs/method.md §2).
    "quad-plus": {"name": "quad-plus", **_DU, "rotors": _ring(4, "NPNP")},
    "quad-x": {"name": "quad-x", **_DU, "rotors": _ring(4, "NPNP", start=45.0)},
    "hexa-pnpnpn": {"name": "hexa-pnpnpn", **_DU, "rotors": _ring(6, "PNPNPN")},
    "hexa-ppnnpn": {"name": "hexa-ppnnpn", **_DU, "rotors": _ring(6, "PPNNPN")},
    "octo": {"name": "octo", **_DU, "rotors": _ring(8, "PNPNPNPN")},
    # Coaxial X8: four arms, an upper and a lower rotor of opposite spin on each.
    "coaxial-x8": {
        "name": "coaxial-x8",
        **_DU,
        "rotors": [
            {"angle": 45.0 + 90.0 * i, "spin": s * (1 if i % 2 == 0 else -1)}
            for i in range(4)
            for s in (1, -1)
        ],
    },
    # Coaxial Y6: three arms, two rotors of opposite spin on each.
    "coaxial-y6": {
        "name": "coaxial-y6",
        **_DU,
        "rotors": [{"angle": 120.0 * i, "spin": s} for i in range(3) for s in (1, -1)],
    },
}
# One sentence per preset for `quadcap config list` and docs/config.md.
PRESET_NOTES = {
    "paper": "The paper's quadrotor (Liu et al., CCC 2014): + layout, rotor 1 in front, k_mu = 1.",
    "quad-plus": "A + quadrotor with the Du hexacopter's rotors: rotor 1 in front, then "
    "clockwise seen from above.",
    "quad-x": "An X quadrotor with the Du hexacopter's rotors: rotor 1 front right, then "
    "clockwise seen from above (not PX4's motor order; see px4-quadx).",
    "hexa-pnpnpn": "The Du hexacopter with alternating spins (PNPNPN), rotor 1 in front.",
    "hexa-ppnnpn": "The Du hexacopter with the PPNNPN spin pattern, rotor 1 in front.",
    "octo": "Eight of the Du hexacopter's rotors on a ring, alternating spins, rotor 1 in front.",
    "coaxial-x8": "Four arms in an X, an upper and a lower rotor of opposite spin on each "
    "(rotors 1 and 2 front right).",
    "coaxial-y6": "Three arms, the first in front, two rotors of opposite spin on each "
    "(rotors 1 and 2 in front).",
}
MAX_ROTORS = _core.MAX_ROTORS  # cpp/include/quadcap/rotor_limit.hpp

ROTOR = Table(
    "rotor",
    "One rotor (an item of `airframe.rotors`); keys not given come from `rotor_defaults`.",
    (
        Key(
            "angle",
            "number",
            doc="arm direction from body x (forward) towards y (right)",
            unit="deg",
        ),
        Key("arm", "number", doc="arm length", unit="m", minimum=0.0),
        Key("spin", "integer", doc="sign of the reactive yaw torque (+1 or -1), body FRD"),
        Key("k_mu", "number", doc="reactive torque / thrust ratio", unit="m", minimum=0.0),
        Key("f_min", "number", doc="least thrust", unit="N"),
        Key("f_max", "number", doc="greatest thrust (>= f_min)", unit="N"),
        Key(
            "efficiency",
            "number",
            1.0,
            "eta_i: the column of B_f is scaled by it",
            "1",
            minimum=0.0,
            maximum=1.0,
        ),
    ),
)
ROTOR_DEFAULTS = Table(
    "rotor_defaults",
    "Values every rotor takes unless it sets its own (any key of a rotor).",
    tuple(Key(k.name, k.kind, None, k.doc, k.unit, k.minimum, k.maximum) for k in ROTOR.keys),
)
AIRFRAME = Table(
    "airframe",
    "The vehicle (docs/method.md §2-3). Either every key, or `preset: NAME` with "
    "optional overrides of any key (an overriding `rotor_defaults` is merged into the preset's).",
    (
        Key("preset", "choice", None, "start from a packaged airframe", choices=tuple(PRESETS)),
        Key("name", "string", "custom", "shown in reports and stored in results"),
        Key("mass", "number", doc="vehicle mass", unit="kg", positive=True),
        Key("gravity", "number", 9.81, "gravitational acceleration", "m/s^2", positive=True),
        Key(
            "inertia",
            "list",
            doc="diagonal inertia J_x, J_y, J_z",
            unit="kg m^2",
            positive=True,
            length=3,
        ),
        Key("rotor_defaults", "table", {}, table=ROTOR_DEFAULTS),
        Key(
            "rotors",
            "any",
            doc=f"1 to {MAX_ROTORS} rotors, each a mapping (`rotor` below)",
            type_text="list of mappings",
        ),
    ),
)


def _rotor(data: Any, defaults: dict[str, Any], path: str) -> Rotor:
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping, got {describe(data)}")
    merged = {**{k: v for k, v in defaults.items() if v is not None}, **data}
    v = ROTOR.read(merged, path)
    if v["spin"] not in (-1, 1):
        raise ConfigError(f"{path}.spin: expected +1 or -1, got {v['spin']}")
    if v["f_max"] < v["f_min"]:
        raise ConfigError(
            f"{path}.f_max: expected a number >= f_min ({v['f_min']}), got {v['f_max']}"
        )
    return Rotor(
        v["angle"], v["arm"], v["spin"], v["k_mu"], v["f_min"], v["f_max"], v["efficiency"]
    )


def parse_airframe(data: Any, path: str = "airframe") -> Airframe:
    """An ``airframe:`` mapping (full parameters, or ``preset: NAME`` with overrides)."""
    if isinstance(data, dict) and data.get("preset") is not None:
        name = AIRFRAME.key("preset").read(data["preset"], f"{path}.preset")
        merged = copy.deepcopy(PRESETS[name])
        for key, value in data.items():
            if key == "rotor_defaults" and isinstance(value, dict):
                value = {**merged["rotor_defaults"], **value}
            merged[key] = value
        merged.pop("preset")
        return parse_airframe(merged, path)
    v = AIRFRAME.read(data, path)
    if v["rotors"] is None:
        raise ConfigError(f"{path}.rotors: missing (required: a list of rotor mappings)")
    items = check_list(v["rotors"], f"{path}.rotors", what="rotor mappings")
    if not 1 <= len(items) <= MAX_ROTORS:
        raise ConfigError(f"{path}.rotors: expected 1 to {MAX_ROTORS} rotors, got {len(items)}")
    defaults = v["rotor_defaults"].values
    rotors = tuple(_rotor(r, defaults, f"{path}.rotors[{i}]") for i, r in enumerate(items))
    inertia = v["inertia"]
    airframe = Airframe(
        v["name"], v["mass"], v["gravity"], (inertia[0], inertia[1], inertia[2]), rotors
    )
    _check_model_finite(airframe, path)
    return airframe


def _check_model_finite(af: Airframe, path: str) -> None:
    """A value finite by itself can still overflow the model (docs/method.md §3): m g and 1/m
    enter G(x) and B(x), 1/J the moments, the rotors' arm, k_mu and f_max B_f and its bounds
    (a mass of 1e308 kg or 1e-320 kg was a C++ "G: must be finite" traceback)."""
    with np.errstate(all="ignore"):
        weight = np.float64(af.mass) * af.gravity
        checks = [
            ("mass", af.mass, [weight, 1.0 / np.float64(af.mass)]),
            ("gravity", af.gravity, [weight]),
            ("inertia", [float(j) for j in af.inertia], [1.0 / np.asarray(af.inertia, float)]),
            ("rotors", "their arm, k_mu and f_max", [af.B_f, af.B_f * af.f_max, af.f_min]),
        ]
    for key, value, derived in checks:
        if not all(np.isfinite(d).all() for d in derived):
            raise ConfigError(
                f"{path}.{key}: {describe(value)} overflows the hover model (m g, 1/m, 1/J or "
                "B_f f is not finite); expected a vehicle of finite scale"
            )


def airframe_preset(name: str) -> Airframe:
    """One of the packaged airframes: paper, quad-plus, quad-x, hexa-pnpnpn, hexa-ppnnpn, octo,
    coaxial-x8, coaxial-y6."""
    return parse_airframe({"preset": name})


def spin_name(spin: int) -> str:
    """A rotor's turning sense seen from above: spin +1 (reactive yaw torque positive in body
    FRD, nose right) is a rotor turning counter-clockwise."""
    return "CCW" if spin > 0 else "CW"


def rotor_position(angle: float) -> str:
    """Where on the vehicle a rotor at `angle` (deg from forward towards right) sits."""
    a = angle % 360.0
    sides = {0.0: "front", 90.0: "right", 180.0: "rear", 270.0: "left"}
    if a in sides:
        return sides[a]
    return ("front " if a < 90 or a > 270 else "rear ") + ("right" if a < 180 else "left")


def _flow(value: Any) -> str:
    """One YAML value on one line (flow style)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1000, sort_keys=False)
    return text.strip().removesuffix("...").strip()


def preset_document(name: str) -> str:
    """A preset written out as a config: its whole airframe, one rotor a line with its number,
    position and turning sense (`quadcap config show NAME`)."""
    if name not in PRESETS:
        raise ConfigError(f"{name}: no such airframe preset (have: {', '.join(PRESETS)})")
    data = PRESETS[name]
    note = f"{PRESET_NOTES[name]} The airframe preset {name} (`airframe: {{preset: {name}}}`)."
    lines = textwrap.wrap(note, 98, initial_indent="# ", subsequent_indent="# ")
    lines.append("airframe:")
    for key, value in data.items():
        if key != "rotors":
            lines.append(f"  {key}: {_flow(value)}")
    lines.append("  rotors:              # angle: deg from forward towards right; spin +1: CCW")
    for i, rotor in enumerate(data["rotors"], start=1):
        item = f"    - {_flow({'angle': float(rotor['angle']), 'spin': rotor['spin']})}"
        where = rotor_position(rotor["angle"])
        lines.append(f"{item:<34}# rotor {i}, {where}, {spin_name(rotor['spin'])}")
    return "\n".join(lines) + "\n"


def preset_table() -> str:
    """The Markdown table of the presets for docs/config.md."""
    out = [
        "| preset | rotors | angle (deg), spin per rotor 1, 2, ... | arm (m) | mass (kg) "
        "| f_max (N) | figure |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in PRESETS:
        af = airframe_preset(name)
        rotors = ", ".join(f"{r.angle:g} {spin_name(r.spin)}" for r in af.rotors)
        arms = sorted({r.arm for r in af.rotors})
        f_max = sorted({r.f_max for r in af.rotors})
        out.append(
            f"| `{name}` | {af.rotor_count} | {rotors} | {', '.join(f'{a:g}' for a in arms)} "
            f"| {af.mass:g} | {', '.join(f'{f:g}' for f in f_max)} "
            f"| [top view](presets/{name}.png) |"
        )
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------- controller


@dataclass(frozen=True)
class LqrWeights:
    q: np.ndarray | None  # 8, state weights (1 / state unit^2); None: Bryson's rule
    r: np.ndarray | None  # 4, control weights on [T, L, M, N] (1 / N^2, 1 / (N m)^2)


@dataclass(frozen=True)
class Controller:
    type: str  # "pd" or "lqr"
    gains: np.ndarray  # 4 x 2, [kp, kd] per channel [T, L, M, N]
    h_ref: float  # m
    psi_ref: float  # rad
    lqr: LqrWeights | None  # None: Bryson's-rule defaults (quadcap.controller)


GAINS = Table(
    "gains",
    "PD gains [kp, kd] per channel on the error (paper eq. 27, damping sign corrected); "
    "defaults: the paper's table 3.",
    tuple(
        Key(c, "list", list(PAPER_GAINS[c]), f"{c} [kp, kd]", minimum=0.0, length=2)
        for c in CHANNELS
    ),
)
REFERENCE = Table(
    "reference",
    "The hover reference x_ref (zero attitude and rates).",
    (
        Key(
            "h",
            "any",
            "initial",
            "reference altitude (`initial`: the initial h)",
            "m",
            type_text="number or `initial`",
        ),
        Key(
            "psi",
            "any",
            "initial",
            "reference yaw (`initial`: the initial psi)",
            "rad",
            type_text="number or `initial`",
        ),
    ),
)
LQR = Table(
    "lqr",
    "LQR weights on the hover linearisation; defaults: Bryson's rule (1 / 1^2 on phi, theta, "
    "psi, h; 1 / 10^2 on p, q, r, v_h; 1 / (channel half-range)^2 on T, L, M, N).",
    (
        Key(
            "Q",
            "vector",
            Derived("Bryson's rule"),
            "state weights",
            "1 / state unit^2",
            minimum=0.0,
            length=8,
        ),
        Key(
            "R",
            "vector",
            Derived("Bryson's rule"),
            "control weights on T, L, M, N",
            "1/N^2, 1/(N m)^2",
            positive=True,
            length=4,
        ),
    ),
)
CONTROLLER = Table(
    "controller",
    "The hover controller of the scenario and of `quadcap epsilon`.",
    (
        Key("type", "choice", "pd", "control law", choices=CONTROLLERS),
        Key("gains", "table", {}, table=GAINS),
        Key("reference", "table", {}, table=REFERENCE),
        Key("lqr", "table", {}, table=LQR),
    ),
)


def _reference(v: Values, name: str, initial: float) -> float:
    value = v[name]
    if value == "initial":
        return initial
    return check_number(value, v.key_path(name))


def parse_controller(data: Any, x0: np.ndarray) -> Controller:
    v = CONTROLLER.read(data, "controller")
    g = v["gains"]
    gains = np.array([g[c] for c in CHANNELS], dtype=float)
    ref = v["reference"]
    lq = v["lqr"]
    lqr = None
    if lq.given:
        lqr = LqrWeights(lq["Q"], lq["R"])  # a missing one is filled in by quadcap.controller
    return Controller(
        type=v["type"],
        gains=gains,
        h_ref=_reference(ref, "h", float(x0[3])),
        psi_ref=_reference(ref, "psi", float(x0[2])),
        lqr=lqr,
    )


# ---------------------------------------------------------------- sim


@dataclass(frozen=True)
class Sim:
    dt: float  # s
    duration: float  # s
    seed: int | None
    initial_state: np.ndarray  # 8, state order
    attitude_limit: float  # rad
    ground: float  # m

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


INITIAL_STATE = Table(
    "initial_state",
    "x(0); defaults: the paper's table 3 (a 0.5 rad tilt in roll and pitch at 10 m).",
    tuple(
        Key(
            s,
            "number",
            PAPER_INITIAL_STATE.get(s, 0.0),
            f"initial {s}",
            "rad"
            if s in ("phi", "theta", "psi")
            else "m"
            if s == "h"
            else "m/s"
            if s == "v_h"
            else "rad/s",
        )
        for s in STATES
    ),
)
CRASH = Table(
    "crash",
    "When a run counts as crashed (it ends there and the crash time is recorded).",
    (
        Key(
            "attitude_limit",
            "number",
            80.0,
            "|phi| or |theta| beyond this",
            "deg",
            positive=True,
            maximum=90.0,
        ),
        Key("ground", "number", 0.0, "h below this", "m"),
    ),
)
SIM = Table(
    "sim",
    "The simulated flight (`quadcap simulate`) and the time step of `quadcap epsilon`.",
    (
        Key(
            "dt",
            "number",
            0.001,
            "time step (truth RK4, filter, controller)",
            "s",
            positive=True,
            maximum=0.1,
        ),
        Key(
            "duration",
            "number",
            10.0,
            f"simulated time (at most {MAX_STEPS:,} steps)",
            "s",
            positive=True,
        ),
        Key(
            "seed",
            "integer",
            None,
            "noise seed (none: the run's seed argument, else a fresh one, printed)",
            minimum=0,
            below=SEED_LIMIT,
        ),
        Key("initial_state", "table", {}, table=INITIAL_STATE),
        Key("crash", "table", {}, table=CRASH),
    ),
)


def parse_sim(data: Any) -> Sim:
    v = SIM.read(data, "sim")
    dt, duration = v["dt"], v["duration"]
    if duration < dt:
        raise ConfigError(f"sim.duration: expected at least one step dt ({dt:g} s), got {duration}")
    if duration / dt > MAX_STEPS:
        raise ConfigError(
            f"sim.duration: {duration:g} s at dt = {dt:g} s is {duration / dt:.3g} steps; "
            f"the limit is {MAX_STEPS:,}"
        )
    init = v["initial_state"]
    x0 = np.array([init[s] for s in STATES], dtype=float)
    crash = v["crash"]
    seed = v["seed"]
    return Sim(
        dt,
        duration,
        None if seed is None else int(seed),
        x0,
        math.radians(crash["attitude_limit"]),
        crash["ground"],
    )


# ---------------------------------------------------------------- noise and estimator


@dataclass(frozen=True)
class TruthNoise:
    process_density: np.ndarray  # 4, (rad/s)^2/s on p, q, r and (m/s)^2/s on v_h
    measurement_variance: np.ndarray  # 8, per sample, state units squared


DEFAULT_R = 0.001  # state unit^2, the simulated truth's measurement variance


@dataclass(frozen=True)
class Estimator:
    tuning: str  # "spectral" (Q, R_d densities: per step value * dt) or "per_step"
    q: np.ndarray  # 4
    r_d: np.ndarray  # 4
    r: np.ndarray  # 8
    p0: np.ndarray  # 12
    guard: float  # fraction of f_max below which k_hat_i holds
    tie_break: float  # N
    r_from_log: bool = False  # R not given: a replay estimates it from the log (r the start)


TRUTH_NOISE = Table(
    "truth_noise",
    "Noise of the simulated truth in physical units (docs/method.md §5.1).",
    (
        Key(
            "process_density",
            "vector",
            0.01,
            "spectral density on p, q, r, v_h (per step: value * dt)",
            "(rad/s)^2/s, (m/s)^2/s",
            minimum=0.0,
            length=4,
        ),
        Key(
            "measurement_variance",
            "vector",
            0.001,
            "per-sample variance of the 8 measured states",
            "state unit^2",
            minimum=0.0,
            length=8,
        ),
    ),
)
ROTOR_HEALTH = Table(
    "rotor_health",
    "Rotor health k_hat from the fault estimate (paper eq. 23).",
    (
        Key(
            "guard",
            "number",
            0.05,
            "hold k_hat_i while rotor i is commanded below this fraction of its f_max",
            "1",
            minimum=0.0,
            maximum=1.0,
        ),
        Key(
            "tie_break",
            "number",
            0.01,
            "weight w of ||k - k_prev||^2 (more than 4 rotors)",
            "N",
            positive=True,
        ),
    ),
)
ESTIMATOR = Table(
    "estimator",
    "The fault EKF (paper table 1, docs/method.md §5.1); defaults consistent with `truth_noise`.",
    (
        Key(
            "tuning",
            "choice",
            "spectral",
            "spectral: Q and R_d are densities (per step: value "
            "* dt); per_step: per-step variances",
            choices=("spectral", "per_step"),
        ),
        Key(
            "Q",
            "vector",
            0.01,
            "process noise on p, q, r, v_h",
            "as `tuning`",
            minimum=0.0,
            length=4,
        ),
        Key(
            "R_d",
            "vector",
            Derived(f"{LOST_THRUST_DENSITY} N^2/s per rotor through diag(B_f B_f^T)"),
            "random-walk noise of d = [d_T, d_L, d_M, d_N]",
            "as `tuning`",
            minimum=0.0,
            length=4,
        ),
        Key(
            "R",
            "vector",
            Derived(f"{DEFAULT_R} (a replay: from the log's innovations, docs/method.md §9.8)"),
            "measurement noise of the 8 states",
            "state unit^2",
            positive=True,
            length=8,
        ),
        Key(
            "P0",
            "vector",
            0.001,
            "initial covariance of [x; d]",
            "squared units",
            positive=True,
            length=12,
        ),
        Key("rotor_health", "table", {}, table=ROTOR_HEALTH),
    ),
)


def default_fault_density(airframe: Airframe) -> np.ndarray:
    """R_d's default: a lost-thrust density per rotor mapped through diag(B_f B_f^T)."""
    bf = airframe.B_f
    return LOST_THRUST_DENSITY * np.einsum("ij,ij->i", bf, bf)


def parse_truth_noise(data: Any) -> TruthNoise:
    v = TRUTH_NOISE.read(data, "truth_noise")
    return TruthNoise(v["process_density"], v["measurement_variance"])


def parse_estimator(data: Any, airframe: Airframe) -> Estimator:
    v = ESTIMATOR.read(data, "estimator")
    r_d = v["R_d"] if v["R_d"] is not None else default_fault_density(airframe)
    r = v["R"] if v["R"] is not None else np.full(8, DEFAULT_R)
    h = v["rotor_health"]
    return Estimator(
        v["tuning"], v["Q"], r_d, r, v["P0"], h["guard"], h["tie_break"], v["R"] is None
    )


# ---------------------------------------------------------------- faults


@dataclass(frozen=True)
class Fault:
    """One rotor's health schedule as the knots of a piecewise-linear k(t), whatever shape the
    config gave (variants.FAULT_SHAPES): what the C++ core's HealthSchedule takes."""

    rotor: int  # 1-based
    times: tuple[float, ...]  # knots of the piecewise-linear health k(t), s
    health: tuple[float, ...]

    @property
    def onset(self) -> float | None:
        """First time k drops below 1, or None if it never does."""
        for j, k in enumerate(self.health):
            if k < 1.0:
                return 0.0 if j == 0 else self.times[j - 1]
        return None


FAULT = Table(
    "faults[i]",
    "One rotor's health schedule k(t) (an item of `faults`): `rotor` plus exactly one of "
    + ", ".join(f"`{name}`" for name in FAULT_SHAPES)
    + ".",
    (
        Key("rotor", "integer", doc="which rotor (1-based)", minimum=1),
        *(shape.key for shape in FAULT_SHAPES.values()),
    ),
)


def _fault(data: Any, rotors: int, path: str) -> Fault:
    given = [s for s in FAULT_SHAPES if isinstance(data, dict) and data.get(s) is not None]
    v = FAULT.read(data, path)
    rotor = v["rotor"]
    if not 1 <= rotor <= rotors:
        raise ConfigError(
            f"{path}.rotor: no such rotor (the airframe has rotors 1..{rotors}), got {rotor}"
        )
    if len(given) != 1:
        which = ", ".join(given) if given else "none"
        raise ConfigError(
            f"{path}: expected exactly one schedule of {', '.join(FAULT_SHAPES)}, got {which}"
        )
    name = given[0]
    times, health = FAULT_SHAPES[name].knots(v[name], f"{path}.{name}")
    return Fault(int(rotor), tuple(map(float, times)), tuple(map(float, health)))


def parse_faults(data: Any, rotors: int) -> tuple[Fault, ...]:
    items = check_list([] if data is None else data, "faults", what="fault mappings")
    faults = tuple(_fault(item, rotors, f"faults[{i}]") for i, item in enumerate(items))
    seen: set[int] = set()
    for i, f in enumerate(faults):
        if f.rotor in seen:
            raise ConfigError(f"faults[{i}].rotor: rotor {f.rotor} already has a fault")
        seen.add(f.rotor)
    return faults


# ---------------------------------------------------------------- assessment


@dataclass(frozen=True)
class RhoFit:
    """rho_hat's surrogate: coefficients of a tau family, a fit-rho file, or (family None) the
    multilinear surrogate on k built from the exact facet table at the start of a run."""

    family: str | None
    coefficients: np.ndarray | None
    file: Path | None


@dataclass(frozen=True)
class TrialSettings:
    """`assessment.epsilon_trials`: the Monte Carlo of `quadcap epsilon`."""

    horizon: float = DEFAULT_HORIZON  # s
    rho: float | None = None  # None: rho_T of the healthy airframe (T = horizon, N = steps)
    steps: int = DEFAULT_STEPS
    tolerance: float = 0.1  # fraction of rho
    trials: int = 10_000
    seed: int = 2014


@dataclass(frozen=True)
class Assessment:
    measure: str  # "recovery" (rho_T) or "acai"
    horizon: float  # T, s (recovery)
    steps: int  # N (recovery)
    rho_fit: RhoFit
    capability_from: str  # "exact" or "fit"
    epsilon: float | None  # None: from epsilon_file, else measured at the start of a run
    epsilon_file: Path | None
    trials: TrialSettings


RHO_FIT = Table(
    "rho_fit",
    "The fitted rho_hat recorded beside the exact one (paper eqs. 24-25). Default: the "
    "multilinear surrogate on k over [0.6, 1]^m built from the exact facet table when the run "
    "starts.",
    (
        Key(
            "family",
            "choice",
            None,
            "fit family (`multilinear` only with `file`)",
            choices=SURROGATES,
        ),
        Key(
            "coefficients",
            "any",
            None,
            "the family's coefficients (quadratic a, b, c; "
            "double_exponential a, b, c, d; fourier2 a0, a1, b1, a2, b2, w)",
            type_text="list of numbers",
        ),
        Key(
            "file",
            "any",
            None,
            "a `quadcap fit-rho` results file (relative to the config's "
            "folder); its measure, T and N must match",
            type_text="file name",
        ),
    ),
)
EPSILON_TRIALS = Table(
    "epsilon_trials",
    "The Monte Carlo of the controller coefficient epsilon (paper eq. 28, docs/method.md "
    "section 6.2).",
    (
        Key(
            "horizon",
            "number",
            DEFAULT_HORIZON,
            "closed-loop time per trial",
            "s",
            positive=True,
            maximum=MAX_HORIZON,
        ),
        Key(
            "rho",
            "any",
            "recovery",
            "initial-error ball radius: `recovery` (rho_T of the "
            "healthy airframe, T = horizon, N = steps) or a number",
            "state norm",
            type_text="`recovery` or number",
        ),
        Key(
            "steps",
            "integer",
            Derived(STEPS_DEFAULT_TEXT),
            "N of that rho_T",
            minimum=1,
            maximum=MAX_ZOH_STEPS,
        ),
        Key(
            "tolerance",
            "number",
            0.1,
            "success: ||x(T) - x_ref|| <= tolerance * rho",
            "1",
            positive=True,
            below=1.0,
        ),
        Key(
            "trials",
            "integer",
            10_000,
            "trials when epsilon is measured for a scenario",
            minimum=1,
            maximum=10_000_000,
        ),
        Key("seed", "integer", 2014, "seed of those trials", minimum=0, below=SEED_LIMIT),
    ),
)
MAX_RHO = 1e6  # a ball radius beyond this is not a state error of a multicopter
ASSESSMENT = Table(
    "assessment",
    "rho_hat and the capability P = max(1 - ||x_hat - x_ref|| / (eps rho_hat), 0) (paper "
    "eqs. 18, 26).",
    (
        Key(
            "measure",
            "choice",
            "recovery",
            "rho: rho_T of the recovery region, or ACAI",
            choices=MEASURES,
        ),
        Key(
            "T",
            "number",
            DEFAULT_HORIZON,
            "horizon of rho_T",
            "s",
            positive=True,
            maximum=MAX_HORIZON,
        ),
        Key(
            "N",
            "integer",
            Derived(STEPS_DEFAULT_TEXT),
            "zero-order-hold steps of rho_T",
            minimum=1,
            maximum=MAX_ZOH_STEPS,
        ),
        Key("rho_fit", "table", {}, table=RHO_FIT),
        Key(
            "capability_from", "choice", "exact", "which rho_hat feeds P", choices=("exact", "fit")
        ),
        Key(
            "epsilon",
            "number",
            Derived("measured at the start of the run (`epsilon_trials`)"),
            "controller coefficient",
            "1",
            positive=True,
            maximum=1.0,
        ),
        Key(
            "epsilon_file",
            "any",
            None,
            "read epsilon from a `quadcap epsilon` results file (same airframe and controller)",
            type_text="file name",
        ),
        Key("epsilon_trials", "table", {}, table=EPSILON_TRIALS),
    ),
)


def _rho_fit(v: Values, base: Path) -> RhoFit:
    family, coefficients, file = v["family"], v["coefficients"], v["file"]
    if file is not None:
        if coefficients is not None:
            raise ConfigError(f"{v.path}: give coefficients or file, not both")
        if family is None:
            raise ConfigError(
                f"{v.key_path('family')}: missing (required with file: one of "
                f"{', '.join(SURROGATES)})"
            )
        return RhoFit(family, None, resolve_path(file, v.key_path("file"), base))
    if family is None:
        if coefficients is not None:
            raise ConfigError(f"{v.key_path('family')}: missing (required with coefficients)")
        return RhoFit(None, None, None)
    if family == SURROGATE:
        raise ConfigError(
            f"{v.key_path('family')}: multilinear comes only from a fit-rho file "
            "(give file: FIT.h5), or leave rho_fit out to build it at the start"
        )
    names = FIT_COEFFICIENTS[family]
    where = v.key_path("coefficients")
    if coefficients is None:
        raise ConfigError(f"{where}: missing (required: {len(names)} numbers {', '.join(names)})")
    items = check_list(coefficients, where, len(names))
    values = np.array([check_number(c, f"{where}[{i}]") for i, c in enumerate(items)])
    return RhoFit(family, values, None)


def parse_assessment(data: Any, base: Path, rotors: int) -> Assessment:
    """The `assessment` section; N and epsilon_trials.steps default by the rotor count."""
    v = ASSESSMENT.read(data, "assessment")
    steps = default_steps(rotors)
    if v["epsilon"] is not None and v["epsilon_file"] is not None:
        raise ConfigError("assessment: give epsilon or epsilon_file, not both")
    eps_file = v["epsilon_file"]
    t = v["epsilon_trials"]
    rho = t["rho"]
    if rho != "recovery":
        rho = check_number(rho, t.key_path("rho"), positive=True, maximum=MAX_RHO)
    trials = TrialSettings(
        t["horizon"],
        None if rho == "recovery" else rho,
        steps if t["steps"] is None else int(t["steps"]),
        t["tolerance"],
        int(t["trials"]),
        int(t["seed"]),
    )
    return Assessment(
        measure=v["measure"],
        horizon=v["T"],
        steps=steps if v["N"] is None else int(v["N"]),
        rho_fit=_rho_fit(v["rho_fit"], base),
        capability_from=v["capability_from"],
        epsilon=v["epsilon"],
        epsilon_file=None
        if eps_file is None
        else resolve_path(eps_file, "assessment.epsilon_file", base),
        trials=trials,
    )


# ---------------------------------------------------------------- log (quadcap replay)

COMMAND_TOPICS = ("actuator_motors", "actuator_outputs")  # PX4 >= 1.14 normalised, then PWM
RATE_TOPICS = ("vehicle_angular_velocity", "sensor_combined")


@dataclass(frozen=True)
class ThrustModel:
    """Logged motor command -> thrust (N) through the throttle s in [0, 1], by the curve of
    `model` (variants.THRUST_MODELS) with that model's `parameters` (None: left to the log's
    parameter or the airframe, as the model's keys say).

    The rotor is stopped (f = 0) below ``stop_below`` and whenever its motor is (PWM below the
    minimum, e.g. 900 us disarmed, or a NaN normalised command), whatever the curve gives there.
    With ``voltage`` V_ref and a logged battery voltage V, the curve is compensated for the
    battery (each model's own way; a = C_b U_b of ``rotor_speed`` is CopterSim's motor model,
    U_b the battery voltage); rows without a logged voltage keep the uncompensated curve."""

    model: str
    parameters: dict[str, float | None]  # the model's own keys of log.thrust
    stop_below: float = 0.0  # throttle below which the rotor is stopped, in [0, 1)
    voltage: float | None = None  # V: battery voltage the curve holds at; None: no compensation


@dataclass(frozen=True)
class EventRule:
    """Where the hover model holds and when a rotor's health makes a fault event
    (quadcap.diagnosis; docs/method.md §9.5-9.7)."""

    min_loss: float = 0.3  # smallest loss of thrust 1 - k an event reports
    evidence: float = 1.0  # s, CUSUM evidence (loss beyond min_loss / 2 in sigmas, summed in time)
    z: float = 3.0  # half-width of the health's interval, standard deviations
    attitude_limit: float = 60.0  # deg, |phi| or |theta| beyond: control lost
    yaw_rate_limit: float = 200.0  # deg/s, |r| beyond: spinning, control lost
    free_fall: float = 0.7  # g, vertical acceleration below -free_fall g: free fall
    ground_force: float = 0.3  # weights, upward force beyond the commanded thrust: on the ground
    ground_effect: float = 1.0  # m above the ground level: rotors in ground effect
    regain: float = 2.0  # s inside every limit before the vehicle counts as under control
    window: float = 0.5  # s, averaging of the vertical acceleration and force
    calibration: float = 5.0  # s of the first hover that calibrate the thrust scale (0: off)


@dataclass(frozen=True)
class LogSettings:
    """How to read a PX4 log: ``motors[j]`` is the rotor (1-based) driven by motor output j;
    start/end (s of the log clock) replace the flight window of vehicle_land_detected."""

    motors: tuple[int, ...]
    commands: str  # actuator_motors, actuator_outputs or auto
    rates: str  # vehicle_angular_velocity, sensor_combined or auto
    pwm_min: float  # us
    pwm_max: float  # us
    pwm_from_log: bool
    thrust: ThrustModel
    events: EventRule
    start: float | None = None
    end: float | None = None


THRUST = Table(
    "thrust",
    "Thrust from the throttle s in [0, 1] (s = (PWM - min) / (max - min) clipped, or the "
    "normalised `actuator_motors` command). " + thrust_doc(),
    (
        Key("model", "choice", "thr_mdl_fac", "thrust model", choices=tuple(THRUST_MODELS)),
        *thrust_keys(),
        Key(
            "stop_below",
            "number",
            0.0,
            "dead band: below this throttle the rotor is stopped (f = 0)",
            "1",
            minimum=0.0,
            below=1.0,
        ),
        Key(
            "voltage",
            "number",
            None,
            "battery voltage at which the curve holds (none: no battery compensation)",
            "V",
            positive=True,
        ),
    ),
)
PWM = Table(
    "pwm",
    "PWM range of `actuator_outputs`.",
    (
        Key("min", "number", 1000.0, "PWM at zero throttle", "us"),
        Key("max", "number", 2000.0, "PWM at full throttle (> min)", "us"),
        Key(
            "from_log",
            "any",
            True,
            "use the log's PWM_MAIN_MIN/MAX parameters when present: per output and per bound, "
            "PWM_MAIN_MIN<n> (-1: unset), then PWM_MAIN_MIN, then PWM_MIN, then this section",
            type_text="true | false",
        ),
    ),
)
EVENTS = Table(
    "events",
    "Fault diagnosis (docs/method.md §9.5-9.7): where the hover model holds, the thrust scale of "
    "the first hover, and the event rule: a row is faulty when the loss 1 - k exceeds `min_loss` "
    "and `z` standard deviations (the estimate's own and the log's healthy scatter).",
    (
        Key(
            "min_loss",
            "number",
            0.3,
            "smallest loss of thrust 1 - k_hat an event reports",
            "1",
            positive=True,
            below=1.0,
        ),
        Key(
            "evidence",
            "number",
            1.0,
            "CUSUM threshold: (loss - min_loss / 2) / sigma summed over time",
            "s",
            positive=True,
        ),
        Key("z", "number", 3.0, "half-width of the health's interval", "sigma", positive=True),
        Key(
            "attitude_limit",
            "number",
            60.0,
            "roll or pitch beyond this: control lost",
            "deg",
            positive=True,
            maximum=90.0,
        ),
        Key(
            "yaw_rate_limit",
            "number",
            200.0,
            "yaw rate beyond this: spinning, control lost (the largest yaw rate PX4 and "
            "ArduCopter command by default: MC_YAWRATE_MAX 200, PILOT_Y_RATE 202.5 deg/s)",
            "deg/s",
            positive=True,
        ),
        Key(
            "free_fall",
            "number",
            0.7,
            "vertical acceleration below -free_fall g: free fall",
            "g",
            positive=True,
            maximum=1.0,
        ),
        Key(
            "ground_force",
            "number",
            0.3,
            "upward force beyond the commanded thrust: on the ground",
            "weights",
            positive=True,
        ),
        Key(
            "regain",
            "number",
            2.0,
            "time inside every limit to count as under control",
            "s",
            minimum=0.0,
        ),
        Key(
            "window",
            "number",
            0.5,
            "averaging of the vertical acceleration and force",
            "s",
            positive=True,
        ),
        Key(
            "ground_effect",
            "number",
            1.0,
            "height above each contact's ground level (the median height where the log sits "
            "on the ground) below which the rows next to it are in ground effect and the "
            "thrust curve does not hold",
            "m",
            minimum=0.0,
        ),
        Key(
            "calibration",
            "number",
            5.0,
            "seconds of the first hover that calibrate the thrust scale (0: off)",
            "s",
            minimum=0.0,
        ),
    ),
)
LOG = Table(
    "log",
    "How `quadcap replay` reads a PX4 flight log (ULog or ulog2csv folder).",
    (
        Key(
            "motors",
            "any",
            Derived("[1, 2, ..., m]"),
            "the rotor (1-based, airframe order) driven by motor output 0, 1, ...",
            type_text="list of rotor numbers",
        ),
        Key(
            "commands",
            "choice",
            "auto",
            "motor command topic (auto: actuator_motors, else actuator_outputs)",
            choices=("auto", *COMMAND_TOPICS),
        ),
        Key(
            "rates",
            "choice",
            "auto",
            "body-rate topic (auto: vehicle_angular_velocity, else sensor_combined)",
            choices=("auto", *RATE_TOPICS),
        ),
        Key("pwm", "table", {}, table=PWM),
        Key("thrust", "table", {}, table=THRUST),
        Key("events", "table", {}, table=EVENTS),
    ),
)


def parse_log(data: Any, rotors: int) -> LogSettings:
    thrust = data.get("thrust") if isinstance(data, dict) else None
    renamed_thrust_model(
        thrust.get("model") if isinstance(thrust, dict) else None, "log.thrust.model"
    )
    v = LOG.read(data, "log")
    motors = list(range(1, rotors + 1))
    if v["motors"] is not None:
        items = check_list(v["motors"], "log.motors", what="rotor numbers")
        motors = [
            int(check_number(x, f"log.motors[{i}]", integer=True)) for i, x in enumerate(items)
        ]
        if sorted(motors) != list(range(1, rotors + 1)):
            raise ConfigError(
                f"log.motors: expected each rotor 1..{rotors} exactly once (the rotor driven "
                f"by motor output 0, 1, ...), got {motors}"
            )
    pwm = v["pwm"]
    if not pwm["max"] > pwm["min"]:
        raise ConfigError(
            f"log.pwm.max: expected a number > min ({pwm['min']:g}), got {pwm['max']}"
        )
    if not isinstance(pwm["from_log"], bool):
        raise ConfigError(
            f"log.pwm.from_log: expected true or false, got {describe(pwm['from_log'])}"
        )
    t = v["thrust"]
    parameters = thrust_parameters(t["model"], t.values, t.given, "log.thrust")
    e = v["events"]
    return LogSettings(
        motors=tuple(int(m) for m in motors),
        commands=v["commands"],
        rates=v["rates"],
        pwm_min=pwm["min"],
        pwm_max=pwm["max"],
        pwm_from_log=pwm["from_log"],
        thrust=ThrustModel(t["model"], parameters, t["stop_below"], t["voltage"]),
        events=EventRule(**{k.name: e[k.name] for k in EVENTS.keys}),
    )


# ---------------------------------------------------------------- the whole config

SECTIONS: tuple[tuple[str, Table], ...] = (
    ("airframe", AIRFRAME),
    ("airframe.rotors[i]", ROTOR),
    ("controller", CONTROLLER),
    ("sim", SIM),
    ("truth_noise", TRUTH_NOISE),
    ("estimator", ESTIMATOR),
    ("faults[i]", FAULT),
    ("assessment", ASSESSMENT),
    ("log", LOG),
)
REFERENCE_INTRO = """# quadcap config reference

Generated from the schema by `quadcap config reference` (CI checks that this file matches).

A config is a YAML file with the sections below. Only `airframe` is required: an airframe
(or `airframe: {preset: NAME}`) plus `faults` is a complete scenario, and every other key takes
the default listed here (the paper's values where it has them, docs/method.md §7). The
commands read only the sections they use: `acai` and `fit-rho` the airframe, `epsilon` also
`controller`, `sim` and `assessment.epsilon_trials`, `replay` also `estimator`, `assessment`
and `log`. Relative file names are taken from the config's folder. YAML aliases are refused.

A minimal scenario:

```yaml
airframe: {preset: hexa-pnpnpn}
faults:
  - rotor: 2
    ramp: {start: 1.0, rate: 0.1, floor: 0.3}
```

Packaged configs and airframe presets (`quadcap config list`, `quadcap config show NAME`,
`quadcap config copy NAME`) can be named wherever a CONFIG is taken: `quadcap acai octo` reads
`airframe: {preset: octo}`. A file of that name in the working directory wins, then a packaged
config, then a preset.

**Numbers are read as YAML 1.2 reads them** (its core schema), not as YAML 1.1 (PyYAML's
default): `1e9` and `.5` are numbers, `010` is 10, `0x10` 16 and `0o17` 15; YAML 1.1's base-60
`1:30` (90), `1_000`, `0b11`, `yes`/`no`/`on`/`off` and dates are text, so a number key refuses
them in one line that names the number YAML 1.1 would have read. Booleans are `true`/`false`.
"""
PRESETS_INTRO = """## Airframe presets

`airframe: {preset: NAME}` starts from one of these (`quadcap config show NAME` prints the whole
airframe and, given a figure file, draws it). Rotors are numbered as listed:
the angle is the arm's direction from body x (forward) towards y (right), so the numbers run
clockwise seen from above; spin +1 (reactive yaw torque positive in body FRD) is a rotor turning
counter-clockwise (CCW) seen from above. The figures are top views, forward up.

**PX4's motor order is not a preset's.** `quad-x` numbers its rotors round the ring, 45, 135,
225, 315 deg (front right, rear right, rear left, front left; rotor 1 CW). The packaged config
`px4-quadx` follows PX4's Quad X motor order, 45, 225, 315, 135 deg (motor 1 front right CCW,
2 rear left CCW, 3 front left CW, 4 rear right CW), so its rotor i is PX4's motor i and a log's
output i-1 (`log.motors`). Start a PX4 airframe from `quadcap config copy px4-quadx`, not from
`quad-x`. The coaxial presets put two rotors of opposite spin at one position (the model has
no upper or lower: they coincide).

"""


# Facet-table builds measured on the project's 2-core machine, shared (load 1.8-3.5; best of
# three where repeated): (rotors, N = 2, 3, 4, 6, 8) as "rows, time" ("" not measured).
N_COST_ROWS = (
    (
        "4 (`quad-x`)",
        "8 rows, < 0.01 s",
        "12, < 0.01 s",
        "16, < 0.01 s",
        "24, < 0.01 s",
        "32, 0.01 s",
    ),
    (
        "6 (`hexa-pnpnpn`)",
        "22, < 0.01 s",
        "177, 0.01 s",
        "1,196, 0.02 s",
        "15,906, 0.7 s",
        "88,792, 0.6 s",
    ),
    (
        "8 (`octo`)",
        "52, 0.01 s",
        "3,318, 0.06 s",
        "48,968, 0.3-0.5 s",
        "1.36e6, 2.8-3.9 s",
        "about 1.2e7 (5 GB), about 2 min (estimated)",
    ),
    ("8 (`coaxial-x8`)", "40, 0.1 s", "1,788, 0.07 s", "34,576, 0.2-0.7 s", "1.18e6, 5.4 s", ""),
    ("10 (ring)", "84, 0.02 s", "21,636, 2.9 s", "4.9e5, 5.9 s", "", ""),
    ("12 (ring)", "148, 0.08 s", "1.3e5, 2.4 s", "2.7e6, 28 s", "", ""),
    ("16 (ring)", "324, 0.46 s", "1.5e6, 21 s", "", "", ""),
)


def n_cost_section() -> str:
    """docs/config.md's "What N costs": the default N per rotor count and measured builds."""
    rows = "\n".join("| " + " | ".join(row) + " |" for row in N_COST_ROWS)
    return f"""## What N costs

rho_T (`assessment.N`, `assessment.epsilon_trials.steps`) is built once per run as a facet
table of the hover model (docs/method.md §4.3-4.4); its size and time grow steeply with N and
the rotor count. The default N is chosen per airframe so that the table builds within about
10 s: {STEPS_DEFAULT_TEXT}; the summary says which N a run used. Builds measured on this
project's 2-core machine, shared (load 1.8-3.5), T = 0.8 s; the memory is about 0.4 kB a row:

| rotors (preset) | N = 2 | N = 3 | N = 4 | N = 6 | N = 8 |
| --- | --- | --- | --- | --- | --- |
{rows}

(octo at N = 7: 4.35e6 rows, 20.5 s.) Before a build the run estimates it from tables at a few
smaller N and states the estimate on stderr when it is longer than 30 s (with a bar against
the estimated time on a terminal); an estimate beyond half the memory or 5 min is refused,
naming the key. At N = 4..8 the estimate is within 2x of the presets' builds (rows and time;
benchmarks/bench_guard.py): about 1 s for the hexacopters at N = 8, 20-65 s for the octocopter
at N = 8. `quadcap rho-convergence CONFIG` shows how rho_T changes with N.
"""


def reference_document() -> str:
    """docs/config.md: the intro, the airframe presets and the table of every key of every
    section."""
    return (
        REFERENCE_INTRO
        + "\n"
        + PRESETS_INTRO
        + preset_table()
        + "\n"
        + "\n"
        + n_cost_section()
        + "\n## Sections\n\n"
        + reference(SECTIONS)
    )


def first_sentence(text: str) -> str:
    """The first whole sentence of a text (a config's leading comment)."""
    flat = " ".join(text.split())
    match = re.match(r"(.+?[.!?])(\s|$)", flat)
    return match.group(1) if match else flat


def config_catalogue() -> list[tuple[str, str, str]]:
    """(name, "config" or "preset", first sentence) of every packaged config, then of every
    airframe preset that no packaged config shadows (`quadcap config list`)."""
    out = []
    configs = packaged_configs()
    for name in configs:
        lines = packaged_config(name).read_text().splitlines()
        head = []
        for line in lines:
            if not line.startswith("#"):
                break
            head.append(line.lstrip("#").strip())
        out.append((name, "config", first_sentence(" ".join(head))))
    for name, note in PRESET_NOTES.items():
        out.append((name, "preset", first_sentence(note)))
    return out


def config_text(name: str) -> tuple[str, str]:
    """(file name, YAML text) of a packaged config or, when none has that name, of an airframe
    preset written out (`quadcap config show` and `copy`)."""
    stem = name.removesuffix(CONFIG_SUFFIX)
    if stem not in packaged_configs() and stem in PRESETS:
        return f"{stem}{CONFIG_SUFFIX}", preset_document(stem)
    if stem not in packaged_configs():
        raise ConfigError(f"{name}: no such packaged config or airframe preset ({_names()})")
    path = packaged_config(stem)
    return path.name, path.read_text()


def _names() -> str:
    return (
        f"configs: {', '.join(packaged_configs())}; "
        f"presets: {', '.join(p for p in PRESETS if p not in packaged_configs())}"
    )


def named_config(name: str) -> Config:
    """CONFIG as the command line takes it: a YAML file, else a packaged config's name, else an
    airframe preset's (the config `airframe: {preset: NAME}`, every other key at its default)."""
    path = Path(name)
    stem = name.removesuffix(CONFIG_SUFFIX)
    if path.exists() or "/" in name or stem in packaged_configs():
        return load_config(find_config(name))
    if stem in PRESETS:
        return parse_config({"airframe": {"preset": stem}}, source=stem)
    raise ConfigError(
        f"{name}: no such file, nor a packaged config or airframe preset ({_names()})"
    )


TOP_KEYS = (
    "airframe",
    "controller",
    "sim",
    "truth_noise",
    "estimator",
    "faults",
    "assessment",
    "log",
)


@dataclass(frozen=True)
class Config:
    """A validated config; `text` is the YAML that was validated, `source` its file."""

    airframe: Airframe
    controller: Controller
    sim: Sim
    truth_noise: TruthNoise
    estimator: Estimator
    faults: tuple[Fault, ...]
    assessment: Assessment
    log: LogSettings
    text: str
    source: str = "<mapping>"

    @property
    def name(self) -> str:
        """The config's file stem (default output names derive from it)."""
        return Path(self.source).stem if self.source != "<mapping>" else self.airframe.name

    @property
    def onset(self) -> float | None:
        onsets = [f.onset for f in self.faults if f.onset is not None]
        return min(onsets) if onsets else None


def parse_config(
    data: dict[str, Any], base: str | Path | None = None, source: str = "<mapping>"
) -> Config:
    """Validates a config mapping; relative file names in it are taken from `base` (the config
    file's folder; default: the working directory)."""
    if not isinstance(data, dict):
        raise ConfigError(f"config: expected a mapping, got {describe(data)}")
    data = plain(data)
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"{key_name(key)}: unknown section (allowed: {', '.join(TOP_KEYS)})")
    if data.get("airframe") is None:
        raise ConfigError("airframe: missing (required: a mapping, or {preset: NAME})")
    folder = Path(base) if base is not None else Path.cwd()
    airframe = parse_airframe(data["airframe"])
    sim = parse_sim(data.get("sim"))
    return Config(
        airframe=airframe,
        controller=parse_controller(data.get("controller"), sim.initial_state),
        sim=sim,
        truth_noise=parse_truth_noise(data.get("truth_noise")),
        estimator=parse_estimator(data.get("estimator"), airframe),
        faults=parse_faults(data.get("faults"), airframe.rotor_count),
        assessment=parse_assessment(data.get("assessment"), folder, airframe.rotor_count),
        log=parse_log(data.get("log"), airframe.rotor_count),
        text=yaml.safe_dump(data, sort_keys=False),
        source=source,
    )


def load_config(path: str | Path) -> Config:
    """Reads and validates a YAML config; ConfigError (one line, naming the key) if it is bad."""
    return parse_config(read_yaml(path), Path(path).parent, str(path))


__all__ = ["REQUIRED", "ConfigError", "Config", "load_config", "parse_config"]
