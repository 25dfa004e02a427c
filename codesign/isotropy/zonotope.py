"""Batched kernels on attainable-acceleration zonotopes ``Z = c0 + sum_i [-g_i, g_i]``.

The support function ``h(u) = u . c0 + sum_i |u . g_i|`` is what the paper calls
``a_max(u)``. Two ways to get its extremes over the unit sphere:

- sampled (the paper's definition): evaluate h on K directions and take min and max;
- exact: ``min_u h(u)`` over the sphere is the distance from the origin to the nearest facet
  plane (when the origin is inside Z), and a facet normal of a 3-D zonotope is the cross
  product of two generators; ``max_u h(u) = max_{z in Z} |z|`` is attained at a vertex, and
  every vertex is an end of an edge of some facet. Both need no K.

Shapes: ``centres`` (B, 3), ``gens`` (B, m, 3); zero generators are allowed (padding).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "sphere_directions",
    "merge_parallel",
    "exact_extrema",
    "sampled_extrema",
    "vertices",
    "PARALLEL_COS",
]

_GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0
#: Generators closer than about 4.5e-7 rad (or antipodal to that) are merged into one segment.
PARALLEL_COS = 1.0 - 1e-13
# Relative tolerance below which a generator counts as lying in a facet plane.
_COPLANAR_TOL = 1e-9
# Keep each chunk's (b, m, K) or (b, P, m) intermediate around this many float64 values.
_CHUNK_VALUES = 1 << 17


def sphere_directions(n_directions: int = 2048) -> np.ndarray:
    """K deterministic, near-uniform unit directions: the spherical Fibonacci lattice.

    Golden-angle spiral over the whole sphere with equal-area z bands,
    ``z_k = 1 - 2 (k + 1/2) / K``. It deliberately contains no antipodal pairs: for a centrally
    symmetric attainable set (``h(u) = h(-u)``) a lattice closed under ``u -> -u`` would repeat
    every value and resolve only K/2 axes, so the sampled eta would not be the paper's K-direction
    eta (the dodecahedron would score 0.915 instead of 0.914 at K = 2048).

    Returns:
      (K, 3) float64 array.
    """
    k_total = int(n_directions)
    if k_total < 2:
        raise ValueError(f"n_directions must be >= 2, got {n_directions}")
    k = np.arange(k_total) + 0.5
    z = 1.0 - 2.0 * k / k_total
    phi = 2.0 * math.pi * k / _GOLDEN
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def merge_parallel(gens: np.ndarray) -> np.ndarray:
    """Fold parallel and antiparallel generators into one segment each (sum of lengths).

    ``[-a, a] + [-b, b] = [-(a + b), a + b]`` when a and b are parallel, so the zonotope is
    unchanged; merged generators become zero rows. Returns a new (B, m, 3) array.
    """
    g = np.array(gens, dtype=np.float64, copy=True)
    norms = np.linalg.norm(g, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(norms[..., None] > 0, g / norms[..., None], 0.0)
    cos = np.matmul(unit, unit.transpose(0, 2, 1))
    m = g.shape[1]
    earlier = np.tril(np.ones((m, m), dtype=bool), -1).T  # earlier[i, j]: i < j
    par = (np.abs(cos) > PARALLEL_COS) & earlier
    has_parent = par.any(axis=1)
    if not has_parent.any():
        return g
    parent = par.argmax(axis=1)
    b_idx, j_idx = np.nonzero(has_parent)
    p_idx = parent[b_idx, j_idx]
    sign = np.sign(cos[b_idx, p_idx, j_idx])[:, None]
    moved = g[b_idx, j_idx] * sign
    g[b_idx, j_idx] = 0.0
    np.add.at(g, (b_idx, p_idx), moved)
    return g


def _chunks(total: int, per_item: int):
    step = max(1, _CHUNK_VALUES // max(per_item, 1))
    for start in range(0, total, step):
        yield slice(start, min(total, start + step))


def exact_extrema(centres: np.ndarray, gens: np.ndarray, *, return_directions: bool = False):
    """Exact ``min_u h(u)`` and ``max_u h(u)`` over the unit sphere.

    Args:
      centres: (B, 3) zonotope centres (zero for bilateral actuators).
      gens: (B, m, 3) half-length generators.
      return_directions: also return the minimising facet normals and maximising directions.

    Returns:
      ``(h_min, h_max)`` each (B,), plus ``(u_min, u_max)`` each (B, 3) when asked.
      ``h_min`` is clipped at 0: a negative value would mean some direction cannot be
      accelerated at all (origin outside Z), and then isotropy is 0 whatever the depth.
    """
    centres = np.asarray(centres, dtype=np.float64)
    g = merge_parallel(gens)
    bsz, m, _ = g.shape
    h_min = np.empty(bsz)
    h_max = np.empty(bsz)
    u_min = np.zeros((bsz, 3))
    u_max = np.zeros((bsz, 3))
    ii, jj = np.triu_indices(m, 1)
    n_pairs = ii.size
    symmetric_all = not np.any(centres)
    for sl in _chunks(bsz, max(n_pairs * m, 1)):
        out = _exact_chunk(centres[sl], g[sl], ii, jj, symmetric_all)
        h_min[sl], h_max[sl], u_min[sl], u_max[sl] = out
    if return_directions:
        return h_min, h_max, u_min, u_max
    return h_min, h_max


def _exact_chunk(c0, g, ii, jj, symmetric):
    bsz, m, _ = g.shape
    rows = np.arange(bsz)
    pair_rows = np.arange(ii.size)
    gc = np.ascontiguousarray(g.transpose(2, 0, 1))  # (3, b, m) components
    gnorm = np.sqrt(gc[0] ** 2 + gc[1] ** 2 + gc[2] ** 2)
    gi, gj = gc[:, :, ii], gc[:, :, jj]  # (3, b, P)
    # Facet normals n = g_i x g_j, one per generator pair, kept as (b, 3, P).
    normal = np.stack([gi[1] * gj[2] - gi[2] * gj[1], gi[2] * gj[0] - gi[0] * gj[2], gi[0] * gj[1] - gi[1] * gj[0]], axis=1)
    nnorm = np.sqrt(np.einsum("bcp,bcp->bp", normal, normal))
    valid = nnorm > 1e-12 * gnorm[:, ii] * gnorm[:, jj]
    dots = np.matmul(g, normal)  # (b, m, P) = g_k . n
    # g_i . n and g_j . n are zero up to rounding; make them exactly zero.
    dots[:, ii, pair_rows] = 0.0
    dots[:, jj, pair_rows] = 0.0
    # c_out sums the generators with the sign of g_k . n: the centre of the facet with normal n
    # when only g_i and g_j lie in it. n . c_out = sum_k |n . g_k| gives h(n) for free.
    c_out = np.matmul(gc.transpose(1, 0, 2), np.sign(dots))  # (b, 3, P)
    abs_sum = np.einsum("bcp,bcp->bp", normal, c_out)
    shift = np.einsum("bcp,bc->bp", normal, c0)
    with np.errstate(invalid="ignore", divide="ignore"):
        h_pos = (abs_sum + shift) / nnorm  # h(+n)
        h_neg = (abs_sum - shift) / nnorm  # h(-n)
    h_facet = np.where(valid, np.minimum(h_pos, h_neg), np.inf)
    best = h_facet.argmin(axis=1)
    h_min = h_facet[rows, best]
    flip = np.where(h_neg[rows, best] < h_pos[rows, best], -1.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        u_min = normal[rows, :, best] * (flip / nnorm[rows, best])[:, None]

    # A third generator (nearly) in a facet plane needs the general vertex enumeration.
    np.abs(dots, out=dots)
    dots[:, ii, pair_rows] = np.inf
    dots[:, jj, pair_rows] = np.inf
    gmax = gnorm.max(axis=1)
    flagged = np.any((dots.min(axis=1) <= _COPLANAR_TOL * nnorm * gmax[:, None]) & valid, axis=1)

    # Generic facets are parallelograms c_out +- g_i +- g_j; |v|^2 from dot products.
    x = np.einsum("bcp,cbp->bp", c_out, gi)
    y = np.einsum("bcp,cbp->bp", c_out, gj)
    z = np.einsum("cbp,cbp->bp", gi, gj)
    sq = np.einsum("bcp,bcp->bp", c_out, c_out) + gnorm[:, ii] ** 2 + gnorm[:, jj] ** 2
    if symmetric:
        combos = np.stack([x + y + z, x - y - z, -x + y - z, -x - y + z])
        pick = combos.argmax(axis=0)
        norms2 = np.where(valid, sq + 2.0 * np.take_along_axis(combos, pick[None], 0)[0], -np.inf)
        best_p = norms2.argmax(axis=1)
        h_max2 = norms2[rows, best_p]
        k = pick[rows, best_p]
        a = np.where(k <= 1, 1.0, -1.0)[:, None]
        b = np.where((k == 0) | (k == 3), 1.0, -1.0)[:, None] * a
        vbest = c_out[rows, :, best_p] + a * gi[:, rows, best_p].T + b * gj[:, rows, best_p].T
    else:
        co = c_out.transpose(0, 2, 1)
        gi3, gj3 = gi.transpose(1, 2, 0), gj.transpose(1, 2, 0)
        h_max2, vbest = _best_vertex(c0, [co + a * gi3 + b * gj3 for a in (1.0, -1.0) for b in (1.0, -1.0)], valid, False)
    if flagged.any():
        f = np.flatnonzero(flagged)
        h_max2[f], vbest[f] = _general_vertices(c0[f], g[f], ii, jj, valid[f], symmetric)

    # Rank <= 1 (all legs on one axis): no facet pair; Z is a segment c0 +- g.
    degenerate = ~valid.any(axis=1)
    if degenerate.any():
        gsum = g[degenerate].sum(axis=1)
        ends = np.stack([c0[degenerate] + gsum, c0[degenerate] - gsum], axis=1)
        en = np.linalg.norm(ends, axis=-1)
        h_max2[degenerate] = en.max(axis=1) ** 2
        vbest[degenerate] = ends[np.arange(en.shape[0]), en.argmax(axis=1)]
        h_min[degenerate] = 0.0
        u_min[degenerate] = 0.0
    h_max = np.sqrt(h_max2)
    with np.errstate(invalid="ignore", divide="ignore"):
        u_max = np.where(h_max[:, None] > 0, vbest / h_max[:, None], 0.0)
    return np.maximum(h_min, 0.0), h_max, u_min, u_max


def _best_vertex(c0, cand, valid, symmetric):
    if not symmetric:
        cand = [c0[:, None, :] + s * v for v in cand for s in (1.0, -1.0)]
    verts = np.stack(cand, axis=2)  # (b, P, V, 3)
    norms2 = np.einsum("bpvc,bpvc->bpv", verts, verts)
    norms2 = np.where(valid[..., None], norms2, -np.inf)
    flat = norms2.reshape(norms2.shape[0], -1)
    arg = flat.argmax(axis=1)
    rows = np.arange(flat.shape[0])
    return flat[rows, arg], verts.reshape(flat.shape[0], -1, 3)[rows, arg]


def _facet_edge_ends(g, ii, jj) -> list[np.ndarray]:
    """Vertex candidates of the centred zonotope for every generator pair, coplanar legs included.

    The facet with normal n = g_i x g_j is c_out + zonogon(coplanar generators). Its edges along
    g_e have ends c_out +- t_e +- g_e, where t_e sums the other coplanar generators with the
    sign they have along the in-plane edge normal n x g_e; pair (i, j) supplies the edges along
    g_i and g_j. Returns eight (b, P, 3) arrays; pairs of parallel generators give junk rows
    that callers mask out.
    """
    pair_rows = np.arange(ii.size)
    gnorm = np.linalg.norm(g, axis=-1)
    normal = np.cross(g[:, ii], g[:, jj])  # (b, P, 3)
    nnorm = np.linalg.norm(normal, axis=-1)
    dots = np.matmul(normal, g.transpose(0, 2, 1))  # (b, P, m)
    coplanar = np.abs(dots) <= _COPLANAR_TOL * nnorm[..., None] * gnorm[:, None, :]
    coplanar[:, pair_rows, ii] = True
    coplanar[:, pair_rows, jj] = True
    c_out = np.matmul(np.where(coplanar, 0.0, np.sign(dots)), g)
    cand = []
    for e_idx in (ii, jj):
        ge = g[:, e_idx]
        w = np.cross(normal, ge)
        d2 = np.matmul(w, g.transpose(0, 2, 1))
        mask = coplanar.copy()
        mask[:, pair_rows, e_idx] = False
        t = np.matmul(np.where(mask, np.sign(d2), 0.0), g)
        cand += [c_out + a * t + b * ge for a in (1.0, -1.0) for b in (1.0, -1.0)]
    return cand


def _general_vertices(c0, g, ii, jj, valid, symmetric):
    """Farthest vertex when some facet holds more than two generators (coplanar legs)."""
    return _best_vertex(c0, _facet_edge_ends(g, ii, jj), valid, symmetric)


def sampled_extrema(centres: np.ndarray, gens: np.ndarray, directions: np.ndarray):
    """``min_k h(u_k)`` and ``max_k h(u_k)`` over the rows of ``directions`` (K, 3).

    When every centre is zero and ``directions`` is closed under ``u -> -u`` (second half the
    negated first half), only its first half is evaluated (``h(u) = h(-u)``). Returns
    ``(h_min, h_max, k_min, k_max)``: values (B,) and the row indices (B,) into ``directions``
    where they occur.
    """
    centres = np.asarray(centres, dtype=np.float64)
    g = merge_parallel(gens)
    u = np.asarray(directions, dtype=np.float64)
    k_total = u.shape[0]
    half = (k_total + 1) // 2
    symmetric = not np.any(centres) and _is_symmetric_lattice(u)
    u_eval = u[:half] if symmetric else u
    ut = np.ascontiguousarray(u_eval.T)
    bsz = g.shape[0]
    # Drop generators that are zero in every batch member (merged antipodal legs).
    keep = np.any(g != 0.0, axis=(0, 2))
    g = np.ascontiguousarray(g[:, keep])
    m = g.shape[1]
    h_min = np.empty(bsz)
    h_max = np.empty(bsz)
    k_min = np.empty(bsz, dtype=np.int64)
    k_max = np.empty(bsz, dtype=np.int64)
    for sl in _chunks(bsz, m * u_eval.shape[0]):
        vals = np.matmul(g[sl], ut)  # (b, m, K') sensitivities c_i(u_k) times half-lengths
        np.abs(vals, out=vals)
        h = vals.sum(axis=1)
        if not symmetric:
            h += centres[sl] @ ut
        k_min[sl] = h.argmin(axis=1)
        k_max[sl] = h.argmax(axis=1)
        rows = np.arange(h.shape[0])
        h_min[sl] = h[rows, k_min[sl]]
        h_max[sl] = h[rows, k_max[sl]]
    return h_min, h_max, k_min, k_max


def _is_symmetric_lattice(u: np.ndarray) -> bool:
    k_total = u.shape[0]
    half = (k_total + 1) // 2
    rest = k_total - half
    return bool(np.array_equal(u[half:], -u[:rest]))


def vertices(centre: np.ndarray, gens: np.ndarray) -> np.ndarray:
    """All vertices of one zonotope (V, 3), without duplicates (to 1e-9 relative).

    Enumerated from the edges of each facet as in :func:`exact_extrema`; for rank < 3 the
    points returned span the flat set.
    """
    c0 = np.asarray(centre, dtype=np.float64).reshape(3)
    g = merge_parallel(np.asarray(gens, dtype=np.float64)[None])[0]
    g = g[np.any(g != 0, axis=1)]
    m = len(g)
    if m == 0:
        return c0[None].copy()
    if m == 1:
        return np.stack([c0 + g[0], c0 - g[0]])
    ii, jj = np.triu_indices(m, 1)
    gnorm = np.linalg.norm(g, axis=1)
    valid = np.linalg.norm(np.cross(g[ii], g[jj]), axis=1) > 1e-12 * gnorm[ii] * gnorm[jj]
    ends = np.concatenate([v[0][valid] for v in _facet_edge_ends(g[None], ii, jj)])
    pts = np.concatenate([c0 + ends, c0 - ends])
    scale = max(float(np.abs(pts).max()), 1e-300)
    _, idx = np.unique(np.round(pts / scale, 9), axis=0, return_index=True)
    return pts[np.sort(idx)]
