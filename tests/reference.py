"""Independent NumPy references for the compiled kernels (used by tests and benchmarks only)."""

from __future__ import annotations

import itertools

import numpy as np


def attainable_zonotope(b_f, f_min, f_max):
    """(generators scaled by half-widths, centre) of {B_f f : f_min <= f <= f_max}."""
    b_f = np.asarray(b_f, dtype=float)
    m = b_f.shape[1]
    lo = np.broadcast_to(np.asarray(f_min, dtype=float), (m,))
    hi = np.broadcast_to(np.asarray(f_max, dtype=float), (m,))
    return b_f * (hi - lo) / 2, b_f @ ((hi + lo) / 2)


def facet_distances(generators, offset):
    """d_S for every subset S of n-1 generators of rank n-1, by SVD (docs/method.md §4.2 steps
    2-3)."""
    n, m = generators.shape
    out = []
    for subset in itertools.combinations(range(m), n - 1):
        if n == 1:
            xi = np.ones(1)
        else:
            u, s, _ = np.linalg.svd(generators[:, subset])
            if s.min() <= 1e-10 * max(s.max(), 1e-300):
                continue  # rank deficient: not a facet normal
            xi = u[:, -1]
        rest = [j for j in range(m) if j not in subset]
        out.append(np.abs(xi @ generators[:, rest]).sum() - abs(xi @ offset))
    return np.array(out)


def toolbox_margin(d):
    """min d_S if every d_S >= 0, else -min |d_S|; 0 below 1e-10 or without facets."""
    if d.size == 0:
        return 0.0
    value = d.min() if d.min() >= 0 else -np.abs(d).min()
    return 0.0 if abs(value) < 1e-10 else float(value)


def acai(b_f, f_min, f_max, g):
    generators, centre = attainable_zonotope(b_f, f_min, f_max)
    return toolbox_margin(facet_distances(generators, centre - np.asarray(g, dtype=float)))


def acai_vectorised(b_f, f_min, f_max, g):
    """The same computation with the subsets stacked (the benchmark's NumPy baseline)."""
    generators, centre = attainable_zonotope(b_f, f_min, f_max)
    n, m = generators.shape
    subsets = np.array(list(itertools.combinations(range(m), n - 1)))
    u, s, _ = np.linalg.svd(generators[:, subsets].transpose(1, 0, 2))
    keep = s.min(axis=1) > 1e-10 * s.max(axis=1)
    xi = u[keep, :, -1]
    proj = np.abs(xi @ generators)
    mask = np.ones_like(proj, dtype=bool)
    np.put_along_axis(mask, subsets[keep], False, axis=1)
    d = (proj * mask).sum(axis=1) - np.abs(xi @ (centre - np.asarray(g, dtype=float)))
    return toolbox_margin(d)


def kalman_rank(a, b):
    n = a.shape[0]
    blocks = [np.linalg.matrix_power(a, k) @ b for k in range(n)]
    return int(np.linalg.matrix_rank(np.hstack(blocks)))


def effectiveness(angles_deg, arms, spins, k_mu, efficiency=None):
    """4 x m B_f of docs/method.md §2 from rotor geometry."""
    ang = np.deg2rad(np.asarray(angles_deg, dtype=float))
    arms = np.broadcast_to(np.asarray(arms, dtype=float), ang.shape)
    b = np.array(
        [np.ones_like(ang), -arms * np.sin(ang), arms * np.cos(ang), np.asarray(spins) * k_mu]
    )
    return b if efficiency is None else b * np.asarray(efficiency, dtype=float)


def health_at(times, health, t):
    """k(t) of a health schedule's knots: linear between them, held outside, right-continuous
    where a time repeats (a jump); the rule of the C++ HealthSchedule."""
    t = np.asarray(t, dtype=float)
    times, health = np.asarray(times, dtype=float), np.asarray(health, dtype=float)
    j = np.searchsorted(times, t, side="right") - 1  # last knot with times[j] <= t
    out = np.where(j < 0, health[0], health[np.clip(j, 0, None)])
    if len(times) > 1:
        inner = (j >= 0) & (j < len(times) - 1)
        jj = np.clip(j, 0, len(times) - 2)
        t0, t1 = times[jj], times[jj + 1]
        w = np.where(t1 > t0, (t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 1.0)
        out = np.where(inner, health[jj] + w * (health[jj + 1] - health[jj]), out)
    return out
