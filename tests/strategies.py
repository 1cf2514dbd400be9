"""Hypothesis strategies shared by the test modules."""

from __future__ import annotations

from hypothesis import strategies as st

# The sizes of a random recovery problem (reference_recovery.random_system): its seed, n states,
# p channels, p + extra rotors, and N zero-order-hold steps.
RECOVERY_SIZES = {
    "seed": st.integers(0, 2**31 - 1),
    "n": st.integers(1, 5),
    "p": st.integers(1, 3),
    "extra": st.integers(0, 2),
    "steps": st.integers(1, 3),
}


@st.composite
def airframe_configs(draw, rotor_counts=(4, 6)):
    """An ``airframe:`` mapping: m evenly spaced rotors (jittered by up to 10 deg), alternating
    spins, random mass, inertia, arm, k_mu and thrust ceiling."""
    m = draw(st.sampled_from(rotor_counts))
    jitter = draw(st.lists(st.floats(-10, 10), min_size=m, max_size=m))
    return {
        "name": "random",
        "mass": draw(st.floats(1.0, 2.0)),
        "gravity": 9.8,
        "inertia": draw(st.lists(st.floats(0.02, 0.08), min_size=3, max_size=3)),
        "rotor_defaults": {
            "arm": draw(st.floats(0.2, 0.35)),
            "k_mu": draw(st.floats(0.05, 1.0)),
            "f_min": 0.0,
            "f_max": draw(st.floats(5.0, 8.0)),
        },
        "rotors": [
            {"angle": i * 360.0 / m + jitter[i], "spin": 1 if i % 2 == 0 else -1} for i in range(m)
        ],
    }
