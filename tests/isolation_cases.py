"""Random fault scenarios on the six- and eight-rotor airframes, and how well the health fit
and the sparsest explanation name the faulty rotors (tests/test_isolation.py asserts the
goals, benchmarks/validate_isolation.py prints the table).

A case is the packaged hexa-scenario (PNPNPN) or octo-scenario with its faults replaced by
one or two step faults at t = 1 s on rotors drawn without replacement, each to a level drawn
uniformly from [0.3, 0.8], run to 2.5 s; its assessment uses a fixed fit instead of a facet
table (rotor isolation does not depend on the margin). Scored on every step from 1 s after
the fault to the end:
- lowest: the faulty rotors have the lowest k_hat at every such step;
- named: the run summary's sparsest explanation is exactly the faulty set;
- among: the faulty set is one of several explanations the data cannot tell apart.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import yaml
from quadcap import parse_config, simulate
from quadcap.schema import packaged_config

AIRFRAMES = ("hexa-scenario", "octo-scenario")
FAULT_AT, SETTLE, DURATION = 1.0, 1.0, 2.5  # s
LEVELS = (0.3, 0.8)


def base_config(name: str) -> dict:
    with open(packaged_config(name)) as f:
        data = yaml.safe_load(f)
    data["assessment"] = {
        "measure": "recovery",
        "T": 0.8,
        "N": 2,
        "capability_from": "fit",
        "epsilon": 0.4,
        "rho_fit": {"family": "quadratic", "coefficients": [0.0, 0.0, 1.0]},
    }
    data["sim"]["duration"] = DURATION
    return data


@dataclass(frozen=True)
class Outcome:
    faulty: tuple[int, ...]  # 1-based
    levels: tuple[float, ...]
    seed: int
    lowest: bool
    named: bool
    among: bool


def run_case(base: dict, faulty: tuple[int, ...], levels: tuple[float, ...], seed: int) -> Outcome:
    data = copy.deepcopy(base)
    data["faults"] = [
        {"rotor": r, "step": {"at": FAULT_AT, "to": lv}}
        for r, lv in zip(faulty, levels, strict=True)
    ]
    data["sim"]["seed"] = seed
    run = simulate(parse_config(data))
    time, k_hat = np.asarray(run.result.time), np.asarray(run.result.k_hat)
    order = np.argsort(k_hat[time >= FAULT_AT + SETTLE], axis=1, kind="stable")
    truth = sorted(faulty)
    lowest = bool(np.all(np.sort(order[:, : len(truth)], axis=1) == np.array(truth) - 1))
    sets = run.summary["faulty_rotors"]
    return Outcome(faulty, levels, seed, lowest, sets == [truth], truth in sets and len(sets) > 1)


def draw_cases(name: str, faults: int, count: int, seed: int) -> list[Outcome]:
    """`count` cases of `faults` faulty rotors on airframe `name`; draws from `seed`."""
    base = base_config(name)
    rotors = len(parse_config(base).airframe.rotors)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        faulty = tuple(int(r) + 1 for r in rng.choice(rotors, faults, replace=False))
        levels = tuple(float(v) for v in rng.uniform(*LEVELS, faults))
        out.append(run_case(base, faulty, levels, int(rng.integers(2**31))))
    return out


def rates(outcomes: list[Outcome]) -> dict[str, float]:
    n = len(outcomes)
    return {
        "lowest": sum(o.lowest for o in outcomes) / n,
        "named": sum(o.named for o in outcomes) / n,
        "among": sum(o.among for o in outcomes) / n,
        "missed": sum(not (o.named or o.among) for o in outcomes) / n,
    }
