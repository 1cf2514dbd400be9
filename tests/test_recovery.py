"""rho_T (docs/method.md §4.3): the C++ enumeration against the NumPy reference, properties,
errors."""

from __future__ import annotations

import time

import numpy as np
import pytest
import quadcap
import reference_recovery as ref
from hypothesis import given, settings
from hypothesis import strategies as st
from quadcap import _core, recovery
from quadcap.recovery import airframe_recovery_degree, recovery_system, subset_count
from strategies import RECOVERY_SIZES


def close(a: float, b: float, rel: float = 1e-9) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-3)


def random_system(seed: int, n: int, p: int, m: int):
    """A random recovery problem whose G is moved off B_f's range a little."""
    rng = np.random.default_rng(seed)
    a, b, bf, lo, hi, g = ref.random_system(rng, n, p, m)
    return a, b, bf, lo, hi, g + rng.normal(size=p) * 0.05


@settings(max_examples=40, deadline=None)
@given(**RECOVERY_SIZES, horizon=st.floats(0.1, 2.0))
def test_matches_numpy_reference_on_random_systems(seed, n, p, extra, steps, horizon):
    a, b, bf, lo, hi, g = random_system(seed, n, p, p + extra)
    got = quadcap.recovery_degree(a, b, bf, lo, hi, g, horizon, steps)
    want = ref.recovery_degree(a, b, bf, lo, hi, g, horizon, steps)
    assert close(got, want), (got, want)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 6), p=st.integers(1, 4))
def test_zero_order_hold_matches_scipy(seed, n, p):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, n)), rng.normal(size=(n, p))
    ad, bd = _core.zero_order_hold(a, b, 0.13)
    ad_ref, bd_ref = ref.zero_order_hold(a, b, 0.13)
    np.testing.assert_allclose(ad, ad_ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(bd, bd_ref, rtol=1e-12, atol=1e-13)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 5), count=st.integers(1, 9))
def test_plane_enumeration_matches_reference_margin(seed, n, count):
    rng = np.random.default_rng(seed)
    gens = rng.normal(size=(n, count))
    centre = rng.normal(size=n) * 0.3
    got = _core.zonotope_margin(gens, centre, np.zeros(n))
    assert close(got, ref.zonotope_margin(gens, centre, np.zeros(n)))


def test_plane_enumeration_handles_rank_deficient_generators():
    rng = np.random.default_rng(3)
    base = rng.normal(size=(4, 3))
    gens = np.hstack(
        [base, base[:, :1] * 2.0, (base @ [1.0, -1.0, 0.5])[:, None], rng.normal(size=(4, 2))]
    )
    centre = rng.normal(size=4) * 0.1
    assert close(
        _core.zonotope_margin(gens, centre, np.zeros(4)),
        ref.zonotope_margin(gens, centre, np.zeros(4)),
    )


@pytest.mark.parametrize("steps", [1, 2, 3, 5])
def test_paper_quadrotor_matches_reference(steps):
    af = quadcap.airframe_preset("paper")
    system = recovery_system(af)
    got = quadcap.recovery_degree(*system, 0.8, steps)
    assert close(got, ref.recovery_degree(*system, 0.8, steps))


def test_paper_quadrotor_properties():
    af = quadcap.airframe_preset("paper")
    # One step: 4 generators cannot span 8 states, so the recoverable set has no interior.
    assert airframe_recovery_degree(af, 0.8, 1) == 0.0
    rho = [airframe_recovery_degree(af, 0.8, n) for n in (2, 4, 8)]
    assert 0 < rho[0] <= rho[1] <= rho[2]  # nested refinements N -> 2N can only grow
    # Longer horizons recover more.
    assert airframe_recovery_degree(af, 1.6, 4) > airframe_recovery_degree(af, 0.8, 4)
    # A dead rotor: hover is impossible, the recoverable set loses its interior.
    assert airframe_recovery_degree(af.with_efficiency([1, 0, 1, 1]), 0.8, 4) == 0.0
    # Too weak to hover (every rotor at 60 %): the origin is outside.
    assert airframe_recovery_degree(af.with_efficiency([0.6] * 4), 0.8, 4) < 0.0


def test_threads_do_not_change_the_result():
    a, b, bf, lo, hi, g = random_system(7, 6, 3, 4)
    one = quadcap.recovery_degree(a, b, bf, lo, hi, g, 0.5, 3, threads=1)
    two = quadcap.recovery_degree(a, b, bf, lo, hi, g, 0.5, 3, threads=2)
    assert one == two


def test_sign_convention_matches_acai():
    # With A = 0 and B = I the N-step set is N * dt * (U - G): its margin scales ACAI's.
    af = quadcap.airframe_preset("hexa-pnpnpn")
    acai = quadcap.acai(af.B_f, af.f_min, af.f_max, af.hover_point)
    rho = quadcap.recovery_degree(
        np.zeros((4, 4)), np.eye(4), af.B_f, af.f_min, af.f_max, af.hover_point, 2.0, 1
    )
    assert close(rho, 2.0 * acai)
    weak = af.with_efficiency([0.3] * 6)
    assert (
        quadcap.recovery_degree(
            np.zeros((4, 4)), np.eye(4), weak.B_f, af.f_min, af.f_max, af.hover_point, 1.0, 1
        )
        < 0
    )


def test_subset_count():
    assert subset_count(8, 4, 5) == 77_520
    assert subset_count(8, 4, 10) == 18_643_560


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"T": 0.0}, "T: expected a number > 0"),
        ({"T": -1.0}, "T: expected a number > 0"),
        ({"T": "long"}, "T: expected a number"),
        ({"N": 0}, "N: expected a number >= 1"),
        ({"N": 2.5}, "N: expected a whole number"),
        ({"A": np.zeros((8, 7))}, "A: expected a square matrix"),
        ({"B": np.zeros((7, 4))}, "B: expected 8 rows"),
        ({"B_f": np.zeros((3, 4))}, "B_f: expected 4 rows"),
        ({"G": np.zeros(3)}, "G: expected 4 entries"),
        ({"f_min": np.zeros(3)}, "f_min, f_max: expected a scalar or 4 entries"),
        ({"f_min": 7.0}, "f_min > f_max for rotor 1"),
        ({"A": [["x"] * 8] * 8}, "A: expected numbers"),
        ({"A": -1e4 * np.eye(8), "N": 1, "T": 1.0}, "A: the discretisation e^(A dt)"),
    ],
)
def test_bad_input_names_the_value(change, message):
    af = quadcap.airframe_preset("paper")
    a, b, bf, lo, hi, g = recovery_system(af)
    args = {"A": a, "B": b, "B_f": bf, "f_min": lo, "f_max": hi, "G": g, "T": 0.8, "N": 3}
    args.update(change)
    with pytest.raises(ValueError) as info:
        quadcap.recovery_degree(**args)
    text = str(info.value)
    assert message in text and "\n" not in text


def test_estimate_is_exact_where_the_structure_is_known():
    # Paper quadrotor: 4 N hyperplanes (decoupled double integrators, README); the estimate
    # extrapolates tables built at smaller N and must find that count.
    system = recovery_system(quadcap.airframe_preset("paper"))
    est = recovery.estimate_enumeration(system, 0.8, 20)
    assert est.rows == pytest.approx(80, rel=1e-9)
    assert est.basis.startswith("extrapolated")
    # Hexacopter, N = 7: within a factor 2 of the rows actually built.
    af = quadcap.airframe_preset("hexa-pnpnpn")
    est = recovery.estimate_enumeration(recovery_system(af), 0.8, 7)
    built = recovery.recovery_table(af, 0.8, 7, allow_large=True).size
    assert built / 2 < est.rows < 2 * built


def _guard_against_builds(preset: str, steps: int, repeats: int) -> tuple[float, float, float]:
    """(estimated / built rows, estimated / built seconds, built seconds): estimate and build
    interleaved `repeats` times on 2 threads, the median of each pair's ratio of seconds (a
    pair shares the machine's load of its moment: on a loaded CI machine one build took 1.23 s
    against 0.72 s idle while its estimate's sample ran unslowed, a ratio of 0.49)."""
    system = recovery_system(quadcap.airframe_preset(preset))
    ratios, builds, rows = [], [], 0
    for _ in range(repeats):
        est = recovery.estimate_enumeration(system, 0.8, steps, threads=2)
        start = time.perf_counter()
        rows = _core.FacetTable.recovery(*system, 0.8, steps, threads=2, max_rows=2**62).size
        builds.append(time.perf_counter() - start)
        ratios.append(est.seconds / builds[-1])
    return est.rows / rows, float(np.median(ratios)), float(np.median(builds))


# Builds shorter than this are not held to the time ratio: a preemption on a loaded machine
# doubles them. Rows are exact counts, held to it in every case.
TIMEABLE_BUILD = 0.25
FAST_GUARD = [("paper", n) for n in range(4, 9)] + [("hexa-pnpnpn", n) for n in range(4, 9)]
FAST_GUARD += [("octo", 4), ("octo", 5)]
SLOW_GUARD = [(p, n) for p in ("hexa-ppnnpn", "coaxial-y6") for n in range(4, 9)]
SLOW_GUARD += [("octo", 6), ("octo", 7)]


@pytest.mark.sampled(3)  # all of them, with the time, in the slow test below
@pytest.mark.parametrize("preset, steps", FAST_GUARD)
def test_estimated_rows_are_within_2x_of_the_built_table(preset, steps):
    rows, _, _ = _guard_against_builds(preset, steps, repeats=1)
    assert 0.5 <= rows <= 2.0, rows


@pytest.mark.slow  # a ratio of times: each pair shares its moment's load, but not always
@pytest.mark.parametrize("preset, steps", [("hexa-pnpnpn", 8), ("octo", 4)])
def test_estimated_time_is_within_2x_of_the_build(preset, steps):
    # The packaged scenarios' N (hexa-scenario, octo-scenario).
    rows, seconds, built = _guard_against_builds(preset, steps, repeats=3)
    assert 0.5 <= rows <= 2.0, rows
    if built >= TIMEABLE_BUILD:
        assert 0.5 <= seconds <= 2.0, (seconds, built)


@pytest.mark.slow
@pytest.mark.parametrize("preset, steps", FAST_GUARD + SLOW_GUARD)
def test_estimated_rows_and_time_are_within_2x_of_the_build(preset, steps):
    rows, seconds, built = _guard_against_builds(preset, steps, repeats=3)
    assert 0.5 <= rows <= 2.0, rows
    if built >= TIMEABLE_BUILD:
        assert 0.5 <= seconds <= 2.0, (seconds, built)


def test_the_estimate_is_cheap():
    # The octocopter at N = 8 (the costliest calibration of the packaged airframes: up to N = 4).
    system = recovery_system(quadcap.airframe_preset("octo"))
    start = time.process_time()
    est = recovery.estimate_enumeration(system, 0.8, 8, threads=2)
    assert time.process_time() - start < 2.0  # CPU seconds of both threads: about 0.4 idle
    assert est.basis == "extrapolated from N = 1, 2, 3, 4"


def test_huge_enumeration_is_refused_before_work():
    af = quadcap.airframe_preset("hexa-pnpnpn")
    a, b, bf, lo, hi, g = recovery_system(af)
    start = time.perf_counter()
    with pytest.raises(ValueError) as info:
        quadcap.recovery_degree(a, b, bf, lo, hi, g, 0.8, 40)
    text = str(info.value)
    assert text.startswith("N: 40 steps give a facet table of about") and "\n" not in text
    with pytest.raises(ValueError, match="N: 40 steps"):
        recovery.recovery_table(af, 0.8, 40)
    assert time.perf_counter() - start < 5.0  # the estimate, not the enumeration


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["hexa-pnpnpn", "coaxial-y6"])
def test_hexacopters_match_reference(preset):
    system = recovery_system(quadcap.airframe_preset(preset))
    assert close(quadcap.recovery_degree(*system, 0.8, 3), ref.recovery_degree(*system, 0.8, 3))
