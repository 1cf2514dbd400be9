"""CertifiedMargin: the exact margin along a k path from certified candidate rows equals the full
table evaluation (FacetTable.margin) at every step, jumps and dead rotors included."""

from __future__ import annotations

import numpy as np
import pytest
import quadcap
from quadcap import _core
from quadcap.recovery import acai_table, recovery_system, recovery_table


def health_path(rng: np.random.Generator, m: int, steps: int) -> np.ndarray:
    """A slowly degrading rotor 1 under estimator-like noise, with jumps: rotor 2 dies at once,
    comes back, and a jump of the whole vector."""
    k = np.ones(m)
    path = []
    for i in range(steps):
        k = k + rng.normal(0.0, 2e-3, m)
        k[0] -= 2e-4
        if i == steps // 3:
            k[1] = 0.0  # a rotor dying at once
        if i == steps // 2:
            k[1] = 0.8
        if i == 2 * steps // 3:
            k = rng.uniform(0.5, 1.0, m)
        k = np.clip(k, 0.0, 1.0)
        if steps // 3 <= i < steps // 2:
            k[1] = 0.0
        path.append(k.copy())
    return np.array(path)


@pytest.mark.parametrize(("preset", "steps"), [("paper", 8), ("hexa-pnpnpn", 3), ("octo", 2)])
def test_certified_equals_full_table_on_paths(preset, steps):
    table = recovery_table(quadcap.airframe_preset(preset), 0.8, steps)
    m = table.rotors
    path = health_path(np.random.default_rng(steps), m, 3000)
    certified = _core.CertifiedMargin(table)
    values = np.array([certified(k) for k in path])
    np.testing.assert_array_equal(values, table.margins(path))
    if table.size > 16:
        # The certificate does the work: far fewer full passes than steps.
        assert certified.refills[0] < len(path) / 10


def test_certified_acai_and_random_jumps():
    table = acai_table(quadcap.airframe_preset("hexa-ppnnpn"))
    rng = np.random.default_rng(3)
    certified = _core.CertifiedMargin(table, candidates=2)
    cases = rng.uniform(0.0, 1.0, size=(500, 6))
    cases[rng.uniform(size=cases.shape) < 0.1] = 0.0
    values = np.array([certified(k) for k in cases])
    np.testing.assert_array_equal(values, table.margins(cases))


@pytest.mark.slow  # a cross-check over the hexacopter scenario's 10 s flight
def test_scenario_exact_margin_is_the_table_value():
    from quadcap import config as qc
    from quadcap import scenario as sc
    from quadcap.schema import packaged_config

    cfg = qc.load_config(packaged_config("hexa-scenario.yaml"))
    run = sc.simulate(cfg)
    table = sc.exact_margin_table(cfg)
    k_hat = np.asarray(run.result.k_hat)
    np.testing.assert_array_equal(np.asarray(run.result.rho_exact), table.margins(k_hat))
    assert run.result.margin_refills[0] < 50


def test_dead_rotor_rows_match_direct_recomputation():
    af = quadcap.airframe_preset("hexa-pnpnpn")
    a, b, bf, lo, hi, g = recovery_system(af)
    table = recovery_table(af, 0.8, 2)
    certified = _core.CertifiedMargin(table)
    for dead in ([0], [0, 3], [1, 2, 4]):
        k = np.full(6, 0.9)
        k[dead] = 0.0
        direct = quadcap.recovery_degree(a, b, bf * k, lo, hi, g, 0.8, 2)
        assert certified(k) == pytest.approx(direct, rel=1e-9, abs=1e-10)
