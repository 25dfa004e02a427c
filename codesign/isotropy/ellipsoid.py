"""Ellipsoidal surrogates of the attainable-acceleration set and what the paper derives from them.

Two ellipsoids ``E = {c + x : x^T Q^-1 x <= 1}``:

- the analytic one, ``Q = sum_i tau_i_max^2 A_i A_i^T`` (paper, "Dynamic symmetry vs
  redundancy"), cheap and closed-form;
- the Loewner-John ellipsoid, the minimum-volume ellipsoid enclosing the attainable zonotope,
  solved with cvxpy and Clarabel over the zonotope's hull vertices.

Both give ``eta ~ sqrt(lambda_3 / lambda_1)``. **Where they mislead:** an ellipsoid can only
see second moments. Every Platonic layout (octahedron, cube, icosahedron, dodecahedron) has a
symmetry group that acts irreducibly on R^3, so both ellipsoids are spheres and both report
eta = 1, while the support function gives 0.577 (octahedron), 0.707 (cube), 0.851
(icosahedron) and 0.913 (dodecahedron). Use them for the paper's margin and disturbance
arguments, not to rank symmetric designs; the support-function eta ranks them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, spatial

from codesign.errors import UserError
from codesign.isotropy.actuation import ActuationModel
from codesign.isotropy.metrics import as_model, isotropy
from codesign.isotropy.zonotope import vertices
from codesign.morphology import Morphology

__all__ = [
    "Ellipsoid",
    "analytic_ellipsoid",
    "loewner_john_ellipsoid",
    "hull_vertices",
    "stability_margin",
    "acceleration_margin",
    "disturbance_bound",
    "min_energy_torques",
]


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """``{centre + x : x^T Q^-1 x <= 1}``.

    Attributes:
      Q: (3, 3) symmetric positive semi-definite shape matrix (units of acceleration squared).
      centre: (3,) centre.
      kind: ``"analytic"`` or ``"loewner_john"``.
    """

    Q: np.ndarray
    centre: np.ndarray
    kind: str

    @property
    def eigenvalues(self) -> np.ndarray:
        """(3,) eigenvalues lambda_1 >= lambda_2 >= lambda_3 of Q."""
        return np.sort(np.linalg.eigvalsh(self.Q))[::-1]

    @property
    def eta(self) -> float:
        """sqrt(lambda_3 / lambda_1): the ellipsoid's stand-in for dynamic isotropy."""
        lam = self.eigenvalues
        return float(np.sqrt(max(lam[2], 0.0) / lam[0])) if lam[0] > 0 else 0.0

    @property
    def semi_axes(self) -> np.ndarray:
        """(3,) semi-axis lengths sqrt(lambda_k), descending."""
        return np.sqrt(np.clip(self.eigenvalues, 0.0, None))


def analytic_ellipsoid(robot: Morphology | ActuationModel, kind: str = "bilateral", mass_kg: float = 1.0) -> Ellipsoid:
    """``Q = sum_i tau_i_max^2 A_i A_i^T`` (tau_i_max the larger bound magnitude)."""
    model = as_model(robot, kind, mass_kg)
    tau = np.maximum(np.abs(model.lower), np.abs(model.upper))
    a = model.A * tau
    return Ellipsoid(a @ a.T, np.zeros(3), "analytic")


def hull_vertices(robot: Morphology | ActuationModel, kind: str = "bilateral", mass_kg: float = 1.0) -> np.ndarray:
    """(V, 3) vertices of the attainable zonotope's convex hull."""
    model = as_model(robot, kind, mass_kg)
    c0, g = model.zonotope()
    pts = vertices(c0, g)
    if len(pts) < 4 or np.linalg.matrix_rank(pts - pts.mean(axis=0), tol=1e-9 * np.abs(pts).max()) < 3:
        return pts
    return pts[spatial.ConvexHull(pts).vertices]


def loewner_john_ellipsoid(robot: Morphology | ActuationModel, kind: str = "bilateral", mass_kg: float = 1.0) -> Ellipsoid:
    """Minimum-volume ellipsoid enclosing the attainable set (cvxpy, Clarabel).

    Solves ``max log det B  s.t. ||B v + b|| <= 1`` over the hull vertices v, with the points
    scaled to unit size for conditioning; then ``Q = (B^T B)^-1`` and centre ``-B^-1 b``.
    A flat attainable set (legs in one plane) has no enclosing ellipsoid of positive volume:
    ``Q`` is then returned with a zero eigenvalue along the plane normal.
    """
    import cvxpy as cp  # heavy; only needed here

    pts = hull_vertices(robot, kind, mass_kg)
    scale = float(np.abs(pts).max())
    if scale == 0:
        return Ellipsoid(np.zeros((3, 3)), np.zeros(3), "loewner_john")
    p = pts / scale
    centred = p - p.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9) < 3:
        # Degenerate: fit in the spanned subspace via the covariance directions, zero elsewhere.
        _, s, vt = np.linalg.svd(centred, full_matrices=False)
        basis = vt[s > 1e-9]
        sub = _loewner_john_points(centred @ basis.T, cp)
        q = basis.T @ sub[0] @ basis
        return Ellipsoid(q * scale**2, (p.mean(axis=0) + basis.T @ sub[1]) * scale, "loewner_john")
    q, c = _loewner_john_points(p, cp)
    return Ellipsoid(q * scale**2, c * scale, "loewner_john")


#: Above this many hull vertices the convex solve runs on an active set (Clarabel fails on the
#: thousands of nearly coplanar vertices of a many-legged layout, e.g. fibonacci:40).
_DIRECT_POINTS = 400


def _loewner_john_points(p: np.ndarray, cp) -> tuple[np.ndarray, np.ndarray]:
    if len(p) <= _DIRECT_POINTS:
        return _solve_lj(p, cp)
    # The minimum-volume ellipsoid touches at most d (d + 3) / 2 points: solve on the points farthest
    # from the centre, then add every point left outside, until none is.
    centred = p - p.mean(axis=0)
    spread = np.linalg.inv(np.cov(centred.T) + 1e-12 * np.eye(p.shape[1]))
    far = np.einsum("ij,jk,ik->i", centred, spread, centred)
    active = np.zeros(len(p), dtype=bool)
    active[np.argsort(far)[-_DIRECT_POINTS // 2:]] = True
    for _ in range(50):
        q, c = _solve_lj(p[active], cp)
        d = p - c
        inside = np.einsum("ij,ji->i", d, np.linalg.solve(q, d.T))
        outside = (inside > 1.0 + 1e-6) & ~active
        if not outside.any():
            return q, c
        worst = np.flatnonzero(outside)[np.argsort(inside[outside])[::-1][:_DIRECT_POINTS // 2]]
        active[worst] = True
    raise UserError("Loewner-John ellipsoid: the active-set solve did not settle in 50 rounds; leave eta_mvee out "
                    "(codesign isotropy --no-mvee, or surrogate.metrics without eta_mvee)")


def _solve_lj(p: np.ndarray, cp) -> tuple[np.ndarray, np.ndarray]:
    dim = p.shape[1]
    b_mat = cp.Variable((dim, dim), PSD=True)
    b_vec = cp.Variable(dim)
    cons = [cp.norm(b_mat @ p.T + b_vec[:, None], 2, axis=0) <= 1]
    prob = cp.Problem(cp.Maximize(cp.log_det(b_mat)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise UserError(f"Loewner-John ellipsoid: the convex solver failed ({exc}); leave eta_mvee out "
                        "(codesign isotropy --no-mvee, or surrogate.metrics without eta_mvee)") from None
    if prob.status not in ("optimal", "optimal_inaccurate") or b_mat.value is None:
        raise UserError(f"Loewner-John ellipsoid: solver status {prob.status}; leave eta_mvee out "
                        "(codesign isotropy --no-mvee, or surrogate.metrics without eta_mvee)")
    bm = (b_mat.value + b_mat.value.T) / 2.0
    binv = np.linalg.inv(bm)
    return binv @ binv.T, -binv @ b_vec.value


def stability_margin(ellipsoid: Ellipsoid, a_req: np.ndarray) -> np.ndarray:
    """``1 - a_req^T Q^-1 a_req`` for required accelerations (..., 3); negative means infeasible."""
    a = np.asarray(a_req, dtype=np.float64) - ellipsoid.centre
    q_pinv = np.linalg.pinv(ellipsoid.Q)
    return 1.0 - np.einsum("...i,ij,...j->...", a, q_pinv, a)


def acceleration_margin(robot: Morphology | ActuationModel, a_req: np.ndarray, kind: str = "bilateral",
                        mass_kg: float = 1.0) -> float:
    """Exact counterpart of :func:`stability_margin`: ``1 - gauge_Z(a_req)``.

    The gauge is the smallest ``t`` with ``a_req = A tau`` and ``tau`` within ``t`` times the
    bounds (a linear program): 1 at zero demand, 0 on the boundary of the attainable set.
    Only defined for sets centred at the origin (bilateral legs, rods, cables).
    """
    model = as_model(robot, kind, mass_kg)
    if np.any(model.lower + model.upper != 0):
        raise UserError("acceleration_margin needs symmetric bounds (bilateral actuators)")
    a = np.asarray(a_req, dtype=np.float64).reshape(3)
    n = model.n
    f = model.upper
    # variables [tau (n), t]: minimise t s.t. A tau = a, -t f <= tau <= t f
    c = np.zeros(n + 1)
    c[-1] = 1.0
    a_ub = np.vstack([np.hstack([np.eye(n), -f[:, None]]), np.hstack([-np.eye(n), -f[:, None]])])
    res = optimize.linprog(c, A_ub=a_ub, b_ub=np.zeros(2 * n), A_eq=np.hstack([model.A, np.zeros((3, 1))]), b_eq=a,
                           bounds=[(None, None)] * n + [(0, None)], method="highs")
    if res.status == 2:
        return -np.inf  # a_req outside the span of the legs
    if not res.success:
        raise RuntimeError(f"acceleration_margin: linprog failed: {res.message}")
    return float(1.0 - res.x[-1])


def disturbance_bound(robot: Morphology | ActuationModel, method: str = "exact", kind: str = "bilateral") -> float:
    """Largest external force (N) the actuators can cancel whatever its direction.

    Under the quasi-static model the force needed to cancel ``F`` is ``F`` itself, so the bound
    is the smallest support value of the force zonotope (``mass_kg = 1``): ``"exact"`` uses the
    support function, ``"analytic"`` and ``"loewner_john"`` the paper's ``sqrt(lambda_3)``.
    """
    model = as_model(robot, kind, 1.0)
    if method == "exact":
        return isotropy(model, method="exact").a_min
    if method == "analytic":
        return float(analytic_ellipsoid(model).semi_axes[2])
    if method == "loewner_john":
        return float(loewner_john_ellipsoid(model).semi_axes[2])
    raise UserError(f"unknown disturbance bound method {method!r}; expected exact, analytic or loewner_john")


def min_energy_torques(robot: Morphology | ActuationModel, a_des: np.ndarray, kind: str = "bilateral",
                       mass_kg: float = 1.0) -> tuple[np.ndarray, bool]:
    """Minimum-norm efforts ``tau* = A^+ a_des`` and whether they respect the bounds.

    Args:
      a_des: (3,) desired CoM acceleration (m/s^2 for a robot of ``mass_kg``).

    Returns:
      ``(tau, feasible)``: (n,) efforts in N and ``True`` when ``lower <= tau <= upper``.
    """
    model = as_model(robot, kind, mass_kg)
    tau = np.linalg.pinv(model.A) @ np.asarray(a_des, dtype=np.float64).reshape(3)
    feasible = bool(np.all(tau >= model.lower - 1e-9) and np.all(tau <= model.upper + 1e-9))
    return tau, feasible
