"""Airframes: rotor geometry -> control effectiveness B_f, thrust bounds and hover linearisation.

Conventions (docs/method.md §2), fixed here once: virtual control u = [T, L, M, N] (thrust,
roll, pitch, yaw
torque), state x = [phi, theta, psi, h, p, q, r, v_h]. Rotor i at arm angle phi_i (degrees, from
the body x-axis towards y), arm length r_i, spin sign s_i and reactive-torque ratio k_mu
contributes the column eta_i [1, -r_i sin phi_i, r_i cos phi_i, s_i k_mu].
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from quadcap.schema import ConfigError

CHANNELS = ("thrust", "roll", "pitch", "yaw")
STATES = ("phi", "theta", "psi", "h", "p", "q", "r", "v_h")
STATE_UNITS = ("rad", "rad", "rad", "m", "rad/s", "rad/s", "rad/s", "m/s")
FAULT_CHANNELS = ("d_T", "d_L", "d_M", "d_N")  # the fault estimate d, one per channel
FAULT_UNITS = ("N", "N m", "N m", "N m")
# Each channel's position-like and rate-like state (indices into STATES).
_CHANNEL_STATES = {"thrust": (3, 7), "roll": (0, 4), "pitch": (1, 5), "yaw": (2, 6)}
GIVE_UP = {"yaw": "yaw", "height": "thrust"}


@dataclass(frozen=True)
class Rotor:
    angle: float  # deg, arm direction from body x towards y
    arm: float  # m
    spin: int  # +1 / -1: sign of the reactive yaw torque per unit thrust
    k_mu: float  # reactive torque / thrust ratio, m
    f_min: float  # N
    f_max: float  # N
    efficiency: float = 1.0  # eta in [0, 1]


@dataclass(frozen=True)
class Airframe:
    name: str
    mass: float  # kg
    gravity: float  # m/s^2
    inertia: tuple[float, float, float]  # kg m^2, diagonal J_x, J_y, J_z
    rotors: tuple[Rotor, ...]

    @property
    def rotor_count(self) -> int:
        return len(self.rotors)

    @property
    def B_f(self) -> np.ndarray:  # noqa: N802 - the field's name for it
        """4 x m control effectiveness, rows [T, L, M, N], efficiencies applied."""
        ang = np.deg2rad([r.angle for r in self.rotors])
        arm = np.array([r.arm for r in self.rotors])
        cols = np.array(
            [
                np.ones(len(ang)),
                -arm * np.sin(ang),
                arm * np.cos(ang),
                [r.spin * r.k_mu for r in self.rotors],
            ]
        )
        return cols * np.array([r.efficiency for r in self.rotors])

    @property
    def f_min(self) -> np.ndarray:
        return np.array([r.f_min for r in self.rotors])

    @property
    def f_max(self) -> np.ndarray:
        return np.array([r.f_max for r in self.rotors])

    @property
    def hover_point(self) -> np.ndarray:
        """G = [m g, 0, 0, 0]: the virtual control that holds hover."""
        return np.array([self.mass * self.gravity, 0.0, 0.0, 0.0])

    def with_efficiency(self, efficiency: Iterable[float]) -> Airframe:
        eta = list(efficiency)
        if len(eta) != self.rotor_count:
            raise ConfigError(f"efficiency: expected {self.rotor_count} values, got {len(eta)}")
        return replace(
            self,
            rotors=tuple(
                replace(r, efficiency=float(e)) for r, e in zip(self.rotors, eta, strict=True)
            ),
        )

    def hover_linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of docs/method.md §3: x' = A x + B (u - u_hover), on the full 8-state order."""
        a = np.zeros((8, 8))
        a[:4, 4:] = np.eye(4)
        b = np.zeros((8, 4))
        jx, jy, jz = self.inertia
        b[4, 1], b[5, 2], b[6, 3], b[7, 0] = 1 / jx, 1 / jy, 1 / jz, 1 / self.mass
        return a, b


def kept_channels(give_up: Iterable[str] = ()) -> list[int]:
    """Rows of u kept by a degraded model that gives up yaw and / or height (docs/method.md
    §4.2)."""
    dropped = set()
    for item in give_up:
        if item not in GIVE_UP:
            raise ConfigError(f"give-up: expected one of {', '.join(GIVE_UP)}, got {item!r}")
        dropped.add(GIVE_UP[item])
    return [i for i, c in enumerate(CHANNELS) if c not in dropped]


def kept_states(channels: Iterable[int]) -> list[int]:
    """State indices (position-like first, then rates) of the kept virtual-control channels."""
    pairs = [_CHANNEL_STATES[CHANNELS[c]] for c in channels]
    return sorted(p for p, _ in pairs) + sorted(r for _, r in pairs)
