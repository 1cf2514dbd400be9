"""Hover controllability of an airframe, healthy and with rotors failed (docs/method.md
§4.1-4.2)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from quadcap import _core
from quadcap.airframe import CHANNELS, Airframe, kept_channels, kept_states
from quadcap.schema import ConfigError

FAILURES = {"none": 0, "single": 1, "double": 2}


@dataclass(frozen=True)
class Case:
    failed: tuple[int, ...]  # 1-based rotor numbers with efficiency 0
    acai: float  # toolbox-convention margin of the hover point, N or N m
    signed_distance: float  # Euclidean signed distance to the attainable set's boundary
    rank: int  # Kalman rank of the hover linearisation with these rotors
    states: int  # the model's state count (full rank means rank == states)

    @property
    def controllable(self) -> bool:
        """Positive controllability: full Kalman rank and the hover point strictly inside."""
        return self.rank == self.states and self.acai > 0.0

    def as_dict(self) -> dict[str, object]:
        return {
            "failed": list(self.failed),
            "acai": self.acai,
            "signed_distance": self.signed_distance,
            "rank": self.rank,
            "controllable": self.controllable,
        }


def degraded_model(
    airframe: Airframe, give_up: tuple[str, ...] = ()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B_f, G, A, B) restricted to the channels kept when giving up yaw and/or height, with B
    mapping rotor thrusts (B_f applied) into the kept states."""
    rows = kept_channels(give_up)
    if airframe.rotor_count < len(rows):
        kept = ", ".join(CHANNELS[r] for r in rows)
        raise ConfigError(
            f"airframe.rotors: {airframe.rotor_count} rotors but the model controls {len(rows)} "
            f"channels ({kept}); needs at least as many rotors as channels"
        )
    states = kept_states(rows)
    a, b = airframe.hover_linearisation()
    a = a[np.ix_(states, states)]
    b = b[np.ix_(states, rows)]
    return airframe.B_f[rows], airframe.hover_point[rows], a, b


def failure_cases(rotors: int, failures: str) -> list[tuple[int, ...]]:
    """Healthy first, then every combination of up to `failures` failed rotors, rotor order."""
    if failures not in FAILURES:
        raise ConfigError(f"failures: expected one of {', '.join(FAILURES)}, got {failures!r}")
    cases: list[tuple[int, ...]] = [()]
    for count in range(1, FAILURES[failures] + 1):
        cases += list(itertools.combinations(range(1, rotors + 1), count))
    return cases


def assess(
    airframe: Airframe, failures: str = "single", give_up: tuple[str, ...] = ()
) -> list[Case]:
    """ACAI, signed distance and Kalman rank for the healthy airframe and each failure case."""
    b_f, g, a, b = degraded_model(airframe, give_up)
    cases = failure_cases(airframe.rotor_count, failures)
    eta = np.ones((len(cases), airframe.rotor_count))
    for i, failed in enumerate(cases):
        eta[i, [r - 1 for r in failed]] = 0.0
    margins = _core.acai_batch(b_f, airframe.f_min, airframe.f_max, g, eta)
    out = []
    for failed, e, margin in zip(cases, eta, margins, strict=True):
        scaled = b_f * e
        out.append(
            Case(
                failed=failed,
                acai=float(margin),
                signed_distance=_core.signed_distance(scaled, airframe.f_min, airframe.f_max, g),
                rank=_core.kalman_rank(a, b @ scaled),
                states=a.shape[0],
            )
        )
    return out


def format_report(airframe: Airframe, cases: list[Case], give_up: tuple[str, ...] = ()) -> str:
    """The table `quadcap acai` prints."""
    model = "full model" if not give_up else "giving up " + " and ".join(give_up)
    lines = [
        f"{airframe.name}: {airframe.rotor_count} rotors, {model}",
        f"{'failed':>10}  {'ACAI':>10}  {'signed dist':>11}  {'rank':>6}  controllable",
    ]
    for c in cases:
        failed = ",".join(map(str, c.failed)) or "none"
        lines.append(
            f"{failed:>10}  {c.acai:>10.4f}  {c.signed_distance:>11.4f}  "
            f"{c.rank:>3}/{c.states:<2}  {'yes' if c.controllable else 'no'}"
        )
    return "\n".join(lines)
