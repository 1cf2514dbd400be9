"""Rotor isolation with more rotors than equations (docs/method.md §5.2): the weighted health
fit on random single faults, and the sparsest explanation against the airframes' geometry."""

from __future__ import annotations

import itertools

import isolation_cases as ic
import numpy as np
import pytest
from quadcap import airframe_preset, parse_config, replay, simulate
from quadcap.diagnosis import sparsest_explanations
from quadcap.schema import packaged_config, read_yaml
from synthetic_log import LogPlan, write_log

SEED = 2026


@pytest.mark.slow  # a statistical cross-check over many simulated faults
@pytest.mark.parametrize("name", ic.AIRFRAMES)
def test_single_fault_has_the_lowest_health_in_95_percent(name):
    """The goal: the faulty rotor has the lowest k_hat from 1 s after the fault in
    at least 95 % of random single faults (measured 200/200 on both with 200 cases)."""
    outcomes = ic.draw_cases(name, 1, 60, SEED)
    r = ic.rates(outcomes)
    assert r["lowest"] >= 0.95, [o for o in outcomes if not o.lowest]
    assert r["named"] >= 0.95, [o for o in outcomes if not o.named]


def _wrench(preset: str, loss: dict[int, float]):
    af = airframe_preset(preset)
    a = af.B_f * (af.mass * af.gravity / af.rotor_count)  # symmetric airframes: equal hover
    e = np.zeros(af.rotor_count)
    for rotor, value in loss.items():
        e[rotor] = value
    return a, a @ e


@pytest.mark.parametrize("preset", ["hexa-pnpnpn", "octo", "quad-x"])
def test_every_single_loss_is_named_alone(preset):
    af = airframe_preset(preset)
    for rotor in range(af.rotor_count):
        a, d = _wrench(preset, {rotor: 0.4})
        assert sparsest_explanations(a, d, np.full(4, 1e-3)) == [(rotor,)]


def test_opposite_pairs_of_one_spin_cannot_be_told_apart():
    """Octo PNPNPNPN: rotors i and i + 4 sit opposite with the same spin, so losing both equally
    is pure thrust and yaw, which every such pair of that spin also gives."""
    a, d = _wrench("octo", {0: 0.5, 4: 0.5})
    assert sparsest_explanations(a, d, np.full(4, 1e-3)) == [(0, 4), (2, 6)]
    # hexa PNPNPN: opposite rotors have opposite spins, so every opposite pair is pure thrust
    a, d = _wrench("hexa-pnpnpn", {1: 0.3, 4: 0.3})
    assert sparsest_explanations(a, d, np.full(4, 1e-3)) == [(0, 3), (1, 4), (2, 5)]


def test_explanations_agree_with_a_brute_force_search():
    """On random wrench losses of the hexacopter: every set returned explains d (a dense grid
    of its health finds a point within spread), and no smaller set does."""
    rng = np.random.default_rng(SEED)
    a, _ = _wrench("hexa-pnpnpn", {})
    spread = np.array([0.3, 0.05, 0.05, 0.02])
    grid = np.linspace(0.0, 1.0, 41)

    def explains(subset) -> bool:
        if not subset:
            return bool(np.all(np.abs(d) <= spread))
        points = np.array(list(itertools.product(grid, repeat=len(subset))))
        residual = np.abs(points @ a[:, subset].T - d) / spread
        return bool(np.any(residual.max(axis=1) <= 1.0 + 0.03))

    for _ in range(12):
        e = np.zeros(6)
        e[rng.choice(6, 2, replace=False)] = rng.uniform(0.2, 0.7, 2)
        d = a @ e + rng.normal(0.0, 0.5, 4) * spread
        sets = sparsest_explanations(a, d, spread, max_size=2)
        assert sets, d
        size = len(sets[0])
        for subset in sets:
            assert explains(list(subset)), (subset, d)
        for smaller in itertools.combinations(range(6), size - 1):
            assert not explains(list(smaller)), (smaller, d)


def test_a_healthy_wrench_needs_no_faulty_rotor():
    a, _ = _wrench("octo", {})
    assert sparsest_explanations(a, np.array([0.01, 0.0, 0.0, 0.0]), np.full(4, 0.02)) == [()]


def test_replay_of_an_octocopter_names_rotors_it_cannot_tell_apart(tmp_path):
    """A replayed octocopter log with rotors 1 and 5 at 0.5 from 7 s (after the 5 s of hover
    that calibrate the thrust scale): the events on them say that 3 + 7 explain the data as
    well (same spin, opposite sides: the same thrust and yaw; the health fit itself spreads the
    loss over all four, so each of them has an event), while a single fault on rotor 2 is
    named alone."""
    quad = read_yaml(packaged_config("px4-quadx"))

    def events(faults):
        data = read_yaml(packaged_config("octo-scenario"))
        data["faults"] = faults
        data["sim"]["duration"] = 11.0
        for key in ("R", "Q"):
            data["estimator"][key] = quad["estimator"][key]
        data["log"] = {"motors": list(range(1, 9)), "thrust": {"model": "thr_mdl_fac"}}
        data["assessment"] = {
            "measure": "acai",
            "rho_fit": {"family": "quadratic", "coefficients": [0.0, 2.0, -1.0]},
            "epsilon": 0.4,
            "capability_from": "fit",
        }
        config = parse_config(data)
        folder = tmp_path / str(len(faults))
        folder.mkdir()
        log_plan = LogPlan(seed=3, commands="actuator_motors", f_max=6.125)
        ulg, _ = write_log(simulate(config, seed=3), log_plan, folder)
        return replay.replay(ulg, config).summary["events"]

    pair = events([{"rotor": r, "step": {"at": 7.0, "to": 0.5}} for r in (1, 5)])
    assert {e["rotor"] for e in pair} <= {1, 3, 5, 7} and {1, 5} <= {e["rotor"] for e in pair}
    for e in pair:
        assert e["explained_by"] == [[1, 5], [3, 7]], e
    (single,) = events([{"rotor": 2, "step": {"at": 7.0, "to": 0.5}}])
    assert single["rotor"] == 2 and single["explained_by"] == [[2]]
