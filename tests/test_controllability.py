"""ACAI, signed distance and Kalman rank against independent references and published values."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import quadcap
import reference as ref
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear
from scipy.spatial import ConvexHull

# ---------------------------------------------------------------- published numbers
# (docs/method.md §8)


def test_rfly_plus_quadrotor_matches_openha_documentation():
    b_f = ref.effectiveness([0, 90, 180, 270], 0.28, [-1, 1, -1, 1], 0.1)
    assert quadcap.acai(b_f, 0.0, 6.0, [15.0, 0, 0, 0]) == pytest.approx(
        0.7299473938200366, abs=1e-12
    )


def test_du_hexacopter_pnpnpn_healthy_and_single_failures():
    airframe = quadcap.airframe_preset("hexa-pnpnpn")
    g = airframe.hover_point
    assert quadcap.acai(airframe.B_f, airframe.f_min, airframe.f_max, g) == pytest.approx(
        1.4861, abs=5e-5
    )
    # Du et al.: the PNPNPN hexacopter is not controllable after any single rotor failure.
    for i in range(6):
        eta = np.ones(6)
        eta[i] = 0
        assert quadcap.acai(airframe.B_f * eta, airframe.f_min, airframe.f_max, g) == 0.0


def test_du_hexacopter_ppnnpn_table():
    # Du et al. (JGCD 2015), PPNNPN: healthy, then rotor 1..6 failed.
    published = [1.1295, 0.7221, 0.4510, 0.4510, 0.7221, 0.0, 0.0]
    airframe = quadcap.airframe_preset("hexa-ppnnpn")
    eta = np.vstack([np.ones(6), 1 - np.eye(6)])
    got = quadcap.acai_batch(
        airframe.B_f, airframe.f_min, airframe.f_max, airframe.hover_point, eta
    )
    np.testing.assert_allclose(got, published, atol=5e-5)


# ---------------------------------------------------------------- random airframes


@st.composite
def airframes(draw, min_rotors=2, max_rotors=16):
    """Random B_f with 1..4 rows (degraded models), dead rotors and parallel columns."""
    m = draw(st.integers(min_rotors, max_rotors))
    rows = draw(st.sampled_from([r for r in ([0, 1, 2, 3], [0, 1, 2], [0, 1], [0]) if len(r) <= m]))
    angles = draw(st.lists(st.floats(0, 360), min_size=m, max_size=m))
    arms = draw(st.lists(st.floats(0.1, 0.6), min_size=m, max_size=m))
    spins = draw(st.lists(st.sampled_from([-1, 1]), min_size=m, max_size=m))
    k_mu = draw(st.floats(0.01, 1.0))
    eta = draw(st.lists(st.sampled_from([0.0, 1.0, 0.5, 0.9, 0.25]), min_size=m, max_size=m))
    b_f = ref.effectiveness(angles, arms, spins, k_mu, eta)
    # Parallel columns: copy some rotors onto others (a coaxial pair, or an exact twin).
    for _ in range(draw(st.integers(0, 2))):
        i, j = draw(st.integers(0, m - 1)), draw(st.integers(0, m - 1))
        b_f[:, j] = b_f[:, i] * draw(st.sampled_from([1.0, 0.5, 2.0]))
    f_min = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=m, max_size=m)))
    f_max = f_min + np.array(draw(st.lists(st.floats(0.5, 8.0), min_size=m, max_size=m)))
    b_f = b_f[rows]
    centre = b_f @ ((f_min + f_max) / 2)
    # Hover points inside, near the edge and outside.
    g = centre * draw(st.floats(0.0, 1.6))
    g = g + np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=len(rows), max_size=len(rows))))
    return b_f, f_min, f_max, g


def rank_is_ambiguous(b_f):
    """True when some subset of n-1 columns is singular only to within 1e-13..1e-7 (relative):
    two rank tests with the same 1e-10 threshold but different measures may then disagree."""
    n, m = b_f.shape
    for subset in itertools.combinations(range(m), n - 1):
        s = np.linalg.svd(b_f[:, subset], compute_uv=False)
        if s.size and 1e-13 * s.max() < s.min() < 1e-7 * s.max():
            return True
    return False


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(airframes())
def test_acai_equals_numpy_reference(case):
    """Agreement to 1e-9 for well-separated rotors; nearly coplanar columns (drawn here on
    purpose) make some facet normals ill-conditioned (condition up to 1e7), hence 1e-7."""
    b_f, f_min, f_max, g = case
    assume(not rank_is_ambiguous(b_f))
    expected = ref.acai(b_f, f_min, f_max, g)
    assert quadcap.acai(b_f, f_min, f_max, g) == pytest.approx(expected, abs=1e-7, rel=1e-7)


@settings(max_examples=40, deadline=None)
@given(airframes(max_rotors=10), st.integers(1, 6), st.randoms(use_true_random=False))
def test_batch_equals_single_calls(case, cases, rnd):
    b_f, f_min, f_max, g = case
    m = b_f.shape[1]
    eta = np.array(
        [[rnd.choice([0.0, 1.0, rnd.uniform(0.01, 1.0)]) for _ in range(m)] for _ in range(cases)]
    )
    assume(not any(rank_is_ambiguous(b_f * e) for e in (np.ones(m), *eta)))
    got = quadcap.acai_batch(b_f, f_min, f_max, g, eta)
    want = [quadcap.acai(b_f * e, f_min, f_max, g) for e in eta]
    np.testing.assert_allclose(got, want, atol=1e-10, rtol=1e-10)  # normals reused: rounding


def _corners(b_f, f_min, f_max):
    m = b_f.shape[1]
    bits = (np.arange(2**m)[:, None] >> np.arange(m)) & 1
    return (np.where(bits, f_max, f_min)) @ b_f.T


@settings(max_examples=60, deadline=None)
@given(airframes(min_rotors=4, max_rotors=8))
def test_inside_margin_equals_convex_hull_distance(case):
    b_f, f_min, f_max, g = case
    if b_f.shape[0] < 2 or np.linalg.matrix_rank(b_f) < b_f.shape[0]:
        return  # qhull needs a full-dimensional hull
    hull = ConvexHull(_corners(b_f, f_min, f_max))
    # qhull's facets: normal . x + offset <= 0 inside, with unit normals.
    distance = -(hull.equations[:, :-1] @ g + hull.equations[:, -1]).max()
    margin = quadcap.acai(b_f, f_min, f_max, g)
    if distance > 1e-7:
        assert margin == pytest.approx(distance, rel=1e-7, abs=1e-9)
        assert quadcap.signed_distance(b_f, f_min, f_max, g) == pytest.approx(margin)
    elif distance < -1e-7:
        assert margin <= 0.0


@settings(max_examples=80, deadline=None)
@given(airframes(max_rotors=12))
def test_signed_distance_outside_equals_bounded_least_squares(case):
    b_f, f_min, f_max, g = case
    lo, hi = f_min.copy(), f_max.copy()
    fixed = hi - lo < 1e-12
    hi[fixed] += 1e-12
    solution = lsq_linear(b_f, g, bounds=(lo, hi), method="bvls", tol=1e-14)
    outside = np.linalg.norm(b_f @ solution.x - g)
    got = quadcap.signed_distance(b_f, f_min, f_max, g)
    if outside > 1e-6:
        assert got == pytest.approx(-outside, rel=1e-6, abs=1e-8)
    else:
        assert got >= -1e-6


def test_signed_distance_is_the_distance_not_the_toolbox_number():
    # PPNNPN with rotor 5 dead: the toolbox reports 0 (the hover point lies on the extension of a
    # facet) although the point is outside; the signed distance says how far.
    airframe = quadcap.airframe_preset("hexa-ppnnpn")
    b_f = airframe.B_f * [1, 1, 1, 1, 0, 1]
    args = (b_f, airframe.f_min, airframe.f_max, airframe.hover_point)
    assert quadcap.acai(*args) == 0.0
    solution = lsq_linear(b_f, airframe.hover_point, bounds=(airframe.f_min, airframe.f_max))
    distance = np.linalg.norm(b_f @ solution.x - airframe.hover_point)
    assert distance > 0.1
    assert quadcap.signed_distance(*args) == pytest.approx(-distance, rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6),
    st.integers(1, 4),
    st.randoms(use_true_random=False),
)
def test_kalman_rank_equals_numpy(n, p, rnd):
    rng = np.random.default_rng(rnd.randrange(2**32))
    a = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.5)
    b = rng.normal(size=(n, p)) * (rng.random((n, p)) < 0.6)
    assert quadcap.kalman_rank(a, b) == ref.kalman_rank(a, b)


# ---------------------------------------------------------------- argument checks


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.ones((4, 3)), 0, 1, np.zeros(4)), "fewer rotors"),
        ((np.ones((4, 4)), [0, 0], 1, np.zeros(4)), "f_min, f_max"),
        ((np.ones((4, 4)), 2, 1, np.zeros(4)), "f_min > f_max"),
        ((np.ones((4, 4)), 0, 1, np.zeros(3)), "G: expected 4"),
        ((np.full((4, 4), np.nan), 0, 1, np.zeros(4)), "B_f: must be finite"),
        ((np.ones((4, 4)), 0, np.nan, np.zeros(4)), "must be finite"),
    ],
)
def test_bad_arguments_raise_value_error(args, message):
    with pytest.raises(ValueError, match=message):
        quadcap.acai(*args)
    with pytest.raises(ValueError, match=message):
        quadcap.signed_distance(*args)
