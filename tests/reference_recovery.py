"""NumPy reference implementations of the recovery-region kernels (docs/method.md §4.2-4.4), for
the tests
and the benchmark baseline only. Written for clarity and vectorised over subsets."""

from __future__ import annotations

import itertools

import numpy as np
import scipy.linalg

RANK_TOLERANCE = 1e-10
ZERO_MARGIN = 1e-10


def random_system(rng: np.random.Generator, n: int, p: int, m: int):
    """(A, B, B_f, f_min, f_max, G) of a random recovery problem (n states, p channels, m
    rotors), G = B_f f at a random f within the rotor bounds."""
    a = rng.normal(size=(n, n)) * 0.7
    b = rng.normal(size=(n, p))
    bf = rng.normal(size=(p, m))
    lo = rng.uniform(-1.0, 0.0, size=m)
    hi = lo + rng.uniform(0.2, 2.0, size=m)
    return a, b, bf, lo, hi, bf @ rng.uniform(lo, hi)


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, p = b.shape
    aug = np.zeros((n + p, n + p))
    aug[:n, :n] = a * dt
    aug[:n, n:] = b * dt
    e = scipy.linalg.expm(aug)
    return e[:n, :n], e[:n, n:]


def recovery_zonotope(a, b, bf, f_min, f_max, g, horizon, steps):
    """(generators n x N m in rotor-major order, centre): x0 = -sum_k Ad^-(k+1) Bd u_k."""
    m = bf.shape[1]
    lo = np.broadcast_to(np.asarray(f_min, float), (m,))
    hi = np.broadcast_to(np.asarray(f_max, float), (m,))
    ad, bd = zero_order_hold(a, b, horizon / steps)
    ad_inv = np.linalg.inv(ad)
    gens = np.zeros((a.shape[0], steps * m))
    centre = np.zeros(a.shape[0])
    e = ad_inv @ bd
    for k in range(steps):
        for i in range(m):
            gens[:, i * steps + k] = -e @ bf[:, i] * (hi[i] - lo[i]) / 2
        centre -= e @ (bf @ ((hi + lo) / 2) - g)
        e = ad_inv @ e
    return gens, centre


def facet_normals(generators: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals S x n, subsets S x (n-1)) for every subset of n-1 columns of full rank."""
    n, count = generators.shape
    subsets = np.array(list(itertools.combinations(range(count), n - 1)), dtype=int)
    if n == 1:
        return np.ones((1, 1)), np.zeros((1, 0), dtype=int)
    if len(subsets) == 0:
        return np.zeros((0, n)), subsets
    mats = generators.T[subsets].transpose(0, 2, 1)  # S x n x (n-1)
    u, s, _ = np.linalg.svd(mats, full_matrices=True)
    full = s[:, -1] > RANK_TOLERANCE * np.maximum(s[:, 0], 1e-300)
    return u[full, :, -1], subsets[full]


def toolbox(d: np.ndarray) -> float:
    if d.size == 0:
        return 0.0
    value = d.min() if d.min() >= 0 else -np.abs(d).min()
    return 0.0 if abs(value) < ZERO_MARGIN else float(value)


def zonotope_margin(generators, centre, point) -> float:
    normals, _ = facet_normals(generators)
    d = np.abs(normals @ generators).sum(axis=1) - np.abs(normals @ (centre - point))
    return toolbox(d)


def recovery_degree(a, b, bf, f_min, f_max, g, horizon, steps) -> float:
    gens, centre = recovery_zonotope(a, b, bf, f_min, f_max, g, horizon, steps)
    return zonotope_margin(gens, centre, np.zeros(a.shape[0]))


def acai(bf, f_min, f_max, g) -> float:
    m = bf.shape[1]
    lo = np.broadcast_to(np.asarray(f_min, float), (m,))
    hi = np.broadcast_to(np.asarray(f_max, float), (m,))
    return zonotope_margin(bf * (hi - lo) / 2, bf @ ((hi + lo) / 2), np.asarray(g, float))
