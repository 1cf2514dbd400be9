"""Hypothesis strategies shared by the test modules."""

from __future__ import annotations

from hypothesis import strategies as st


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
