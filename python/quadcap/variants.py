"""The variants a config chooses by name, each declared once: the thrust models of a flight log
(`log.thrust.model`) and the shapes of a rotor's health schedule (a fault's `step`, `ramp`,
`points`).

An entry holds the variant's name, the keys it reads (with units, defaults and doc text) and
its function. Everything else follows from the entries: config.py builds the `log.thrust` and
`faults[i]` tables (so validation and the generated docs/config.md) from them, flightlog.py
applies a thrust model through its entry, and every fault shape hands the C++ core the same
thing, the knots of a piecewise-linear k(t) (`_core.HealthSchedule`). Adding a thrust model or
a fault shape is adding its entry here and its test.

Naming: the thrust model f = c_t max(a s + b, 0)^2 is `rotor_speed` (the rotor speed is affine in
throttle); it was called `quadratic`, which is also, and in the paper's words, a family of the
rho_hat(tau) fits (fitting.py). The old spelling is refused with a message naming the new one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quadcap.schema import (
    REQUIRED,
    ConfigError,
    Derived,
    Key,
    Table,
    check_list,
    check_number,
    describe,
)

# ---------------------------------------------------------------- thrust models

# (parameters, throttle s, rotors' airframe f_max N, V / V_ref of each row) -> thrust N
Curve = Callable[[Mapping[str, Any], np.ndarray, np.ndarray, Any], np.ndarray]


@dataclass(frozen=True)
class ThrustCurve:
    """One thrust model: logged throttle s in [0, 1] -> rotor thrust f (N).

    `keys` are the model's own keys of `log.thrust` (a REQUIRED default: the model needs it);
    `log_parameters` name the PX4 parameter a key falls back on when the config leaves it out;
    `former_names` are refused with a message naming the model;
    `formula` and `battery` are the reference's text of the curve and of its battery
    compensation by V / V_ref."""

    name: str
    formula: str
    battery: str
    keys: tuple[Key, ...]
    curve: Curve
    log_parameters: dict[str, str] = field(default_factory=dict)
    former_names: dict[str, str] = field(default_factory=dict)  # refused name -> why renamed


def _thr_mdl_fac(p: Mapping[str, Any], s: np.ndarray, f_max: np.ndarray, ratio: Any) -> np.ndarray:
    top = f_max if p["f_max"] is None else np.full_like(f_max, p["f_max"])
    fac = p["fac"]
    return top * ((1.0 - fac) * s + fac * s**2) * np.square(ratio)


def _rotor_speed(p: Mapping[str, Any], s: np.ndarray, f_max: np.ndarray, ratio: Any) -> np.ndarray:
    return p["c_t"] * np.maximum(p["a"] * s * ratio + p["b"], 0.0) ** 2


def _ardupilot(p: Mapping[str, Any], s: np.ndarray, f_max: np.ndarray, ratio: Any) -> np.ndarray:
    # AP_MotorsMulticopter's curve read backwards: the output s spans spin_min .. spin_max, and
    # thrust is (1 - expo) a + expo a^2 of the throttle ratio a (times V / V_max, as ArduCopter's
    # lift_max has it).
    a = np.clip((s - p["spin_min"]) / (p["spin_max"] - p["spin_min"]), 0.0, 1.0) * ratio
    return f_max * ((1.0 - p["expo"]) * a + p["expo"] * a**2)


THRUST_MODELS: dict[str, ThrustCurve] = {
    c.name: c
    for c in (
        ThrustCurve(
            "thr_mdl_fac",
            "PX4's f = f_max ((1 - fac) s + fac s^2)",
            "f times (V / voltage)^2",
            (
                Key(
                    "fac", "number", Derived("the log's THR_MDL_FAC parameter"), "THR_MDL_FAC", "1"
                ),
                Key(
                    "f_max",
                    "number",
                    Derived("each rotor's airframe f_max"),
                    "thrust at full throttle",
                    "N",
                    positive=True,
                ),
            ),
            _thr_mdl_fac,
            log_parameters={"fac": "THR_MDL_FAC"},
        ),
        ThrustCurve(
            "rotor_speed",
            "f = c_t max(a s + b, 0)^2 (rotor speed a s + b floored at 0, thrust quadratic in it)",
            "w = a s V / voltage + b",
            (
                Key("c_t", "number", REQUIRED, "thrust coefficient", "N s^2"),
                Key("a", "number", REQUIRED, "rotor speed per unit throttle", "rad/s"),
                Key("b", "number", REQUIRED, "rotor speed at zero throttle", "rad/s"),
            ),
            _rotor_speed,
            former_names={"quadratic": "also a family of the rho_hat(tau) fits"},
        ),
        ThrustCurve(
            "ardupilot",
            "ArduCopter's f = f_max ((1 - expo) a + expo a^2), a = (s - spin_min) / (spin_max - "
            "spin_min) clipped to [0, 1]",
            "a times V / voltage (MOT_BAT_VOLT_MAX)",
            (
                Key(
                    "expo",
                    "number",
                    Derived("the log's MOT_THST_EXPO parameter"),
                    "MOT_THST_EXPO",
                    "1",
                ),
                Key(
                    "spin_min",
                    "number",
                    Derived("the log's MOT_SPIN_MIN parameter"),
                    "MOT_SPIN_MIN: the throttle at which thrust starts",
                    "1",
                ),
                Key(
                    "spin_max",
                    "number",
                    Derived("the log's MOT_SPIN_MAX parameter"),
                    "MOT_SPIN_MAX: the throttle of full thrust",
                    "1",
                ),
            ),
            _ardupilot,
            log_parameters={
                "expo": "MOT_THST_EXPO",
                "spin_min": "MOT_SPIN_MIN",
                "spin_max": "MOT_SPIN_MAX",
            },
        ),
    )
}


def thrust_keys() -> tuple[Key, ...]:
    """Every model's keys as keys of the one `log.thrust` mapping: each documented as its
    model's, none required by the mapping itself (parse_log checks the chosen model's)."""
    out = []
    for c in THRUST_MODELS.values():
        for k in c.keys:
            default = Derived(f"required by {c.name}") if k.default is REQUIRED else k.default
            out.append(replace(k, default=default, doc=f"{c.name}: {k.doc}"))
    return tuple(out)


def thrust_doc() -> str:
    """The models' curves and battery compensation, as the reference's text of `log.thrust`."""
    curves = "; ".join(f"`{c.name}`: {c.formula}" for c in THRUST_MODELS.values())
    battery = ", ".join(f"`{c.name}` {c.battery}" for c in THRUST_MODELS.values())
    former = "".join(
        f" `{old}` is the former name of `{c.name}` and is refused ({why})."
        for c in THRUST_MODELS.values()
        for old, why in c.former_names.items()
    )
    return (
        f"{curves}. f = 0 below `stop_below` and while the motor is stopped (PWM below min, NaN "
        "normalised command). With `voltage` and the log's `battery_status`, the curve follows "
        f"the battery voltage V: {battery}.{former}"
    )


def renamed_thrust_model(name: Any, path: str) -> None:
    """ConfigError naming the new name when `name` is a thrust model's former name."""
    for c in THRUST_MODELS.values():
        if isinstance(name, str) and name in c.former_names:
            raise ConfigError(
                f"{path}: {name!r} is now called {c.name} ({name} is "
                f"{c.former_names[name]}); expected one of {', '.join(THRUST_MODELS)}"
            )


def thrust_parameters(
    model: str, values: Mapping[str, Any], given: frozenset[str], path: str
) -> dict[str, Any]:
    """The chosen model's own keys from the validated `log.thrust` values: ConfigError for a
    missing required key or a key of another model."""
    curve = THRUST_MODELS[model]
    own = {k.name for k in curve.keys}
    for other in THRUST_MODELS.values():
        for k in other.keys:
            if k.name in given and k.name not in own:
                raise ConfigError(
                    f"{path}.{k.name}: a key of the {other.name} thrust model, not of {model} "
                    f"(its keys: {', '.join(sorted(own))})"
                )
    for k in curve.keys:
        if k.default is REQUIRED and values[k.name] is None:
            raise ConfigError(f"{path}.{k.name}: missing (required by the {model} model)")
    return {k.name: values[k.name] for k in curve.keys}


# ---------------------------------------------------------------- fault shapes

Knots = tuple[tuple[float, ...], tuple[float, ...]]  # times (s, not decreasing), health k


@dataclass(frozen=True)
class FaultShape:
    """One shape of a rotor's health schedule: `key` is the fault's key that names it (a table
    of the shape's keys, or a value the shape reads itself); `knots` turns its validated value
    (and the key's path, for messages) into the knots of a piecewise-linear k(t), held outside
    them, right-continuous where a time repeats (the C++ HealthSchedule)."""

    key: Key
    knots: Callable[[Any, str], Knots]

    @property
    def name(self) -> str:
        return self.key.name


def _points(value: Any, path: str) -> Knots:
    points = check_list(value, path, what="[t, k] pairs")
    if not points:
        raise ConfigError(f"{path}: expected a list of [t, k] pairs, got []")
    ts: list[float] = []
    ks: list[float] = []
    for i, p in enumerate(points):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ConfigError(f"{path}[{i}]: expected a pair [t, k], got {describe(p)}")
        t = check_number(p[0], f"{path}[{i}][0]")
        if ts and t < ts[-1]:
            raise ConfigError(f"{path}[{i}][0]: times must not decrease, got {t} < {ts[-1]}")
        ts.append(t)
        ks.append(check_number(p[1], f"{path}[{i}][1]", minimum=0.0, maximum=1.0))
    return tuple(ts), tuple(ks)


def _mapping(
    name: str, doc: str, keys: tuple[Key, ...], knots: Callable[[Any, str], Knots]
) -> FaultShape:
    """A shape written as a mapping of its own keys (`step: {at: 1.0, to: 0.5}`)."""
    return FaultShape(Key(name, "table", None, table=Table(name, doc, keys)), knots)


def _health(name: str, doc: str, default: Any = REQUIRED) -> Key:
    """A key holding a rotor health k in [0, 1]."""
    return Key(name, "number", default, doc, "1", minimum=0.0, maximum=1.0)


FAULT_SHAPES: dict[str, FaultShape] = {
    s.name: s
    for s in (
        _mapping(
            "step",
            "k jumps from 1 to `to` at `at`.",
            (
                Key("at", "number", doc="time of the jump", unit="s", minimum=0.0),
                _health("to", "health after it"),
            ),
            lambda v, path: ((v["at"], v["at"]), (1.0, v["to"])),
        ),
        _mapping(
            "ramp",
            "k = 1 - rate (t - start), held at `floor`.",
            (
                Key("start", "number", doc="start of the decline", unit="s", minimum=0.0),
                Key("rate", "number", doc="health lost per second", unit="1/s", positive=True),
                _health("floor", "lowest health", 0.0),
            ),
            lambda v, path: (
                (v["start"], v["start"] + (1.0 - v["floor"]) / v["rate"]),
                (1.0, v["floor"]),
            ),
        ),
        FaultShape(
            Key(
                "points",
                "any",
                None,
                "piecewise-linear [[t0, k0], [t1, k1], ...], held outside, a repeated time is a "
                "jump",
                "s, 1",
                type_text="list of [t, k] pairs",
            ),
            _points,
        ),
    )
}
