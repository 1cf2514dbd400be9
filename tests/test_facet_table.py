"""Facet tables (docs/method.md §4.4): margins equal the direct recomputation for every k in [0,
1]^m."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import quadcap
from hypothesis import given, settings
from quadcap.recovery import acai_table, recovery_system, recovery_table
from reference_recovery import random_system
from strategies import RECOVERY_SIZES


def health_cases(rng: np.random.Generator, m: int, count: int) -> np.ndarray:
    """Random k in [0, 1]^m with exact zeros and ones mixed in, and every 0/1 corner."""
    k = rng.uniform(0.0, 1.0, size=(count, m))
    k[rng.uniform(size=k.shape) < 0.15] = 0.0
    k[rng.uniform(size=k.shape) < 0.15] = 1.0
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=m)))
    near = rng.uniform(0.55, 1.0, size=(count, m))  # mostly inside for the airframes
    return np.vstack([k, corners, near])


def assert_equal_margins(table_values, direct_values):
    table_values, direct_values = np.asarray(table_values), np.asarray(direct_values)
    np.testing.assert_allclose(table_values, direct_values, rtol=1e-9, atol=1e-10)
    # The sign (inside / on / outside) agrees exactly.
    assert (np.sign(table_values) == np.sign(direct_values)).all()


def direct_recovery(af, k, horizon, steps):
    a, b, bf, lo, hi, g = recovery_system(af)
    return quadcap.recovery_degree(a, b, bf * k, lo, hi, g, horizon, steps)


@pytest.mark.parametrize("steps", [2, 3, 5])
def test_paper_recovery_table_equals_direct(steps):
    af = quadcap.airframe_preset("paper")
    table = recovery_table(af, 0.8, steps)
    cases = health_cases(np.random.default_rng(steps), 4, 40)
    direct = [direct_recovery(af, k, 0.8, steps) for k in cases]
    assert_equal_margins(table.margins(cases), direct)
    assert_equal_margins([table.margin(k) for k in cases], direct)
    assert (np.asarray(direct) > 0).any() and (np.asarray(direct) < 0).any()


def test_paper_table_sizes():
    table = recovery_table(quadcap.airframe_preset("paper"), 0.8, 5)
    assert table.subsets == 77_520
    # Three generators of one rotor are dependent (a double integrator per channel), so only
    # subsets with one rotor once and the others twice are full rank (4 * 5 * C(5, 2)^3), and
    # their hyperplanes depend only on the single rotor and its step: 4 * 5 rows.
    assert table.size == 20


@pytest.mark.parametrize("preset", ["paper", "quad-x", "hexa-pnpnpn", "hexa-ppnnpn", "octo"])
def test_acai_table_equals_direct(preset):
    af = quadcap.airframe_preset(preset)
    table = acai_table(af)
    cases = health_cases(np.random.default_rng(11), af.rotor_count, 60)
    direct = [quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point) for k in cases]
    assert_equal_margins(table.margins(cases), direct)


def test_acai_table_single_and_double_failures():
    af = quadcap.airframe_preset("hexa-pnpnpn")
    table = acai_table(af)
    assert table.margin(np.ones(6)) == pytest.approx(1.4861, abs=1e-4)  # Du et al., JGCD 2015
    for failed in itertools.chain(
        itertools.combinations(range(6), 1), itertools.combinations(range(6), 2)
    ):
        k = np.ones(6)
        k[list(failed)] = 0.0
        assert table.margin(k) == pytest.approx(
            quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point), rel=1e-9, abs=1e-12
        )


@settings(max_examples=25, deadline=None)
@given(**RECOVERY_SIZES)
def test_random_recovery_tables_equal_direct(seed, n, p, extra, steps):
    rng = np.random.default_rng(seed)
    m = p + extra
    a, b, bf, lo, hi, g = random_system(rng, n, p, m)
    g = g * 0.5
    table = quadcap.FacetTable.recovery(a, b, bf, lo, hi, g, 0.7, steps)
    cases = health_cases(rng, m, 8)
    direct = [quadcap.recovery_degree(a, b, bf * k, lo, hi, g, 0.7, steps) for k in cases]
    assert_equal_margins(table.margins(cases), direct)
    np.testing.assert_allclose(
        table.clipped_margins(cases), np.maximum(direct, 0.0), rtol=1e-9, atol=1e-10
    )


def test_table_does_not_depend_on_threads():
    a, b, bf, lo, hi, g = recovery_system(quadcap.airframe_preset("hexa-ppnnpn"))
    one = quadcap.FacetTable.recovery(a, b, bf, lo, hi, g, 0.8, 2, threads=1)
    two = quadcap.FacetTable.recovery(a, b, bf, lo, hi, g, 0.8, 2, threads=2)
    assert one.size == two.size
    np.testing.assert_array_equal(one.weights, two.weights)
    np.testing.assert_array_equal(one.centre_offsets, two.centre_offsets)


def test_margin_rejects_bad_health():
    table = acai_table(quadcap.airframe_preset("paper"))
    with pytest.raises(ValueError, match=r"k: expected 4 rotor health values, got 3"):
        table.margin(np.ones(3))
    with pytest.raises(ValueError, match=r"k: rotor health must be in \[0, 1\], got k\[2\]"):
        table.margin(np.array([1.0, 1.0, 1.5, 1.0]))
    with pytest.raises(ValueError, match=r"k: rotor health must be in \[0, 1\]"):
        table.margin(np.array([1.0, np.nan, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"k: expected 4 columns"):
        table.margins(np.ones((2, 5)))


def test_row_limit_is_reported():
    a, b, bf, lo, hi, g = recovery_system(quadcap.airframe_preset("hexa-pnpnpn"))
    with pytest.raises(ValueError, match=r"facet table: more than 10 rows"):
        quadcap.FacetTable.recovery(a, b, bf, lo, hi, g, 0.8, 2, max_rows=10)


@pytest.mark.parametrize(("preset", "steps"), [("paper", 3), ("paper", 5), ("hexa-ppnnpn", 2)])
def test_clipped_margin_equals_clipped_direct(preset, steps):
    af = quadcap.airframe_preset(preset)
    table = recovery_table(af, 0.8, steps)
    cases = health_cases(np.random.default_rng(5), af.rotor_count, 40)
    direct = np.maximum([direct_recovery(af, k, 0.8, steps) for k in cases], 0.0)
    np.testing.assert_allclose(table.clipped_margins(cases), direct, rtol=1e-9, atol=1e-10)
    assert ((table.clipped_margins(cases) > 0) == (direct > 0)).all()
    assert table.pieces <= 2 * table.size


def test_clipped_acai_tables_equal_clipped_direct():
    for preset in ("paper", "hexa-pnpnpn", "octo", "coaxial-x8"):
        af = quadcap.airframe_preset(preset)
        table = acai_table(af)
        cases = health_cases(np.random.default_rng(8), af.rotor_count, 60)
        direct = [quadcap.acai(af.B_f * k, af.f_min, af.f_max, af.hover_point) for k in cases]
        np.testing.assert_allclose(
            table.clipped_margins(cases), np.maximum(direct, 0.0), rtol=1e-9, atol=1e-10
        )


def test_paper_pruning():
    table = recovery_table(quadcap.airframe_preset("paper"), 0.8, 5)
    # Hover needs every rotor above m g / (4 f_max) = 0.6268: the bound is found exactly.
    np.testing.assert_allclose(table.health_low, 1.535 * 9.8 / 24, atol=1e-8)
    assert table.pieces < 2 * table.size
    assert table.clipped_margin(np.array([1.0, 0.62, 1.0, 1.0])) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize(("preset", "steps"), [("paper", 8), ("hexa-pnpnpn", 4)])
def test_larger_tables_equal_direct(preset, steps):
    af = quadcap.airframe_preset(preset)
    table = recovery_table(af, 0.8, steps)
    cases = health_cases(np.random.default_rng(21), af.rotor_count, 10)
    direct = [direct_recovery(af, k, 0.8, steps) for k in cases]
    assert_equal_margins(table.margins(cases), direct)
    np.testing.assert_allclose(
        table.clipped_margins(cases), np.maximum(direct, 0.0), rtol=1e-9, atol=1e-10
    )
