"""Slow, independent references for the isotropy tests (not collected: no ``test_`` prefix).

Nothing here calls ``codesign.isotropy``: the attainable set is built by enumerating every
extreme actuator effort and handing the points to Qhull, and the support function is
evaluated with a plain matrix product, so a shared bug cannot hide in both.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import optimize, spatial

def unit(d: np.ndarray) -> np.ndarray:
    d = np.asarray(d, dtype=np.float64)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def attainable_points(directions: np.ndarray, upper: np.ndarray, lower: np.ndarray | None = None) -> np.ndarray:
    """Every ``sum_i tau_i d_i`` with each ``tau_i`` at one of its bounds: (2^n, 3).

    The zonotope is the convex hull of these points, whatever the degeneracy of the legs.
    """
    d = unit(directions)
    hi = np.asarray(upper, dtype=np.float64)
    lo = -hi if lower is None else np.asarray(lower, dtype=np.float64)
    n = len(d)
    if n > 16:
        raise ValueError("brute force is for small n")
    pick = np.array(list(itertools.product((0.0, 1.0), repeat=n)))
    tau = lo + pick * (hi - lo)
    return tau @ d


def brute_extrema(directions: np.ndarray, upper: np.ndarray, lower: np.ndarray | None = None) -> tuple[float, float]:
    """Exact ``(min_u h(u), max_u h(u))`` over the unit sphere from the convex hull.

    ``max`` is the largest point norm (a convex function peaks at a vertex); ``min`` is the
    smallest facet offset of the hull, clipped at 0 (origin on or outside the set), and 0 when
    the set is flat (Qhull cannot build a 3-D hull: some direction has no extent).
    """
    pts = attainable_points(directions, upper, lower)
    a_max = float(np.linalg.norm(pts, axis=1).max())
    centred = pts - pts.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * max(a_max, 1e-300)) < 3:
        return 0.0, a_max
    hull = spatial.ConvexHull(pts)
    # Qhull's equations are n . x + offset <= 0 inside, with unit normals n.
    a_min = max(0.0, float((-hull.equations[:, 3]).min()))
    return a_min, a_max


def support(directions: np.ndarray, upper: np.ndarray, u: np.ndarray, lower: np.ndarray | None = None) -> np.ndarray:
    """h(u) = sum_i max(lo_i c_i, hi_i c_i), c_i = u . d_i, for directions u (..., 3)."""
    d = unit(directions)
    hi = np.asarray(upper, dtype=np.float64)
    lo = -hi if lower is None else np.asarray(lower, dtype=np.float64)
    c = np.asarray(u, dtype=np.float64) @ d.T
    return np.maximum(c * lo, c * hi).sum(axis=-1)


def random_unit(k: int, seed: int) -> np.ndarray:
    return unit(np.random.default_rng(seed).standard_normal((k, 3)))


def _tangent_basis(u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.eye(3)[int(np.argmin(np.abs(u0)))]
    e1 = np.cross(u0, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u0, e1)


def refine(h, u0: np.ndarray, sign: float) -> tuple[float, np.ndarray]:
    """Polish ``sign * h`` to a local minimum on the sphere, starting at unit ``u0``.

    Nelder-Mead in a tangent-plane chart (no gradients: h has kinks exactly at the minimum).
    Returns ``(h(u*), u*)``.
    """
    e1, e2 = _tangent_basis(u0)

    def chart(x):
        return unit(u0 + x[0] * e1 + x[1] * e2)

    res = optimize.minimize(lambda x: sign * float(h(chart(x))), np.zeros(2), method="Nelder-Mead",
                            options={"xatol": 1e-13, "fatol": 1e-13, "maxiter": 4000,
                                     "initial_simplex": np.array([[0.0, 0.0], [2e-3, 0.0], [0.0, 2e-3]])})
    u = chart(res.x)
    return float(h(u)), u


def vertex_ascent(directions: np.ndarray, upper: np.ndarray, u0: np.ndarray, lower: np.ndarray | None = None) -> float:
    """Climb from each row of ``u0`` (S, 3) to a locally farthest vertex: u <- z(u) / |z(u)|.

    ``z(u)`` is the attainable point furthest along u (each effort at the bound that helps);
    ``h(z / |z|) >= |z| >= h(u)``, so the iteration never goes down and stops at a vertex whose
    own direction selects it again. Nelder-Mead stalls on the near-ties of nearly degenerate
    sets; this does not. Returns the largest vertex norm reached.
    """
    d = unit(directions)
    hi = np.asarray(upper, dtype=np.float64)
    lo = -hi if lower is None else np.asarray(lower, dtype=np.float64)
    u = unit(np.atleast_2d(u0))
    best = np.full(len(u), -np.inf)
    for _ in range(1000):
        z = np.where(u @ d.T > 0, hi, lo) @ d
        norm = np.linalg.norm(z, axis=1)
        up = norm > best
        if not up.any():
            break
        best = np.where(up, norm, best)
        u = np.where(up[:, None] & (norm[:, None] > 0), z / np.maximum(norm, 1e-300)[:, None], u)
    return float(best.max())


def dense_refined_extrema(directions: np.ndarray, upper: np.ndarray, lower: np.ndarray | None = None,
                          n_samples: int = 200_000, n_starts: int = 8, seed: int = 0) -> tuple[float, float]:
    """Sample h on ``n_samples`` random unit directions, then refine the best few of each kind:
    Nelder-Mead for both, plus vertex ascent for the maximum."""
    def h(v):
        return support(directions, upper, v, lower)

    u = random_unit(n_samples, seed)
    vals = h(u)
    order = np.argsort(vals)
    h_min = min(refine(h, u[i], 1.0)[0] for i in order[:n_starts])
    # Near-symmetric sets have many nearly tied local maxima: climb from the top 2 %.
    h_max = vertex_ascent(directions, upper, u[order[-max(n_starts, n_samples // 50):]], lower)
    h_max = max([h_max] + [refine(h, u[i], -1.0)[0] for i in order[-n_starts:]])
    return min(h_min, float(vals.min())), max(h_max, float(vals.max()))


def merge_error_bound(directions: np.ndarray, upper: np.ndarray, parallel_cos: float) -> float:
    """Upper bound on how far merging nearly (anti)parallel legs moves the support function.

    Replacing ``[-a, a] + [-b, b]`` (angle theta between the axes) by ``[-(a + b), a + b]``
    changes h(u) only where u . a and u . b differ in sign, and there by
    ``2 min(|u . a|, |u . b|) <= 2 min(|a|, |b|) sin(theta)``. Exactly parallel legs contribute 0.
    """
    d = unit(directions)
    f = np.asarray(upper, dtype=np.float64)
    cos = d @ d.T
    sin = np.linalg.norm(np.cross(d[:, None, :], d[None, :, :]), axis=-1)
    i, j = np.triu_indices(len(d), 1)
    near = np.abs(cos[i, j]) > parallel_cos
    return float(np.sum(2.0 * np.minimum(f[i], f[j])[near] * sin[i, j][near]))

