"""Recovery of (R, t) candidates from the SDP moment matrix (seed Alg. 1 steps 4-8, §5.2.3, supp. §8).

A tight solution is a convex combination of the 4 lifted symmetric solutions (supp. eq. 105). We read
t from the rank-1 t-block of the top-4 eigenspace, and rotations both from the r-blocks of the
eigenvectors (seed eq. 26) and, robust to eigenvectors mixed across the two eigenvalue pairs, from the
rank-2 moment block Z[r~, r~] whose range is span(r~*, r~') (we scan that plane for rotations).
Every candidate is projected to SO(3) x S^2; the caller keeps the cheapest.
"""
from __future__ import annotations

import numpy as np

from relpose_ros.geometry.essential import symmetric_candidates
from relpose_ros.geometry.so3 import project_so3
from relpose_ros.certificate.shor40.lifting import R_IDX, T_IDX


def _rotation_in_plane(b1: np.ndarray, b2: np.ndarray, grid: int = 180) -> list[np.ndarray]:
    """Rotations R with [1; vec(R)] in span(b1, b2) (b's are 10-vectors): local minima of the
    orthogonality residual along the circle cos(th) b1 + sin(th) b2, normalized to first entry 1."""
    th = np.linspace(0, np.pi, grid, endpoint=False)
    errs = np.full(grid, np.inf)
    mats = [None] * grid
    for k, a in enumerate(th):
        v = np.cos(a) * b1 + np.sin(a) * b2
        if abs(v[0]) < 1e-6:
            continue
        M = (v[1:] / v[0]).reshape(3, 3, order="F")
        errs[k] = np.linalg.norm(M.T @ M - np.eye(3)) + abs(np.linalg.det(M) - 1.0)
        mats[k] = M
    out = []
    for k in range(grid):
        if np.isfinite(errs[k]) and errs[k] <= errs[k - 1] and errs[k] <= errs[(k + 1) % grid]:
            out.append(project_so3(mats[k]))
    return out


def candidates_from_moment(Z: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """All (R, t) candidates suggested by the moment matrix Z (many; the caller picks by cost)."""
    w, V = np.linalg.eigh(0.5 * (Z + Z.T))
    U = V[:, ::-1][:, :4] * np.sqrt(np.maximum(w[::-1][:4], 0.0))
    Ut = U[T_IDX, :]
    t_star = np.linalg.svd(Ut)[0][:, 0]
    rots = []
    for k in range(4):  # seed eq. 26 on each eigenvector, both signs
        u = U[:, k]
        M = u[R_IDX].reshape(3, 3, order="F")
        if np.linalg.norm(M) > 1e-9:
            s = np.sign(u[0]) if abs(u[0]) > 1e-9 else 1.0
            rots += [project_so3(s * M), project_so3(-s * M)]
    wr, Vr = np.linalg.eigh(Z[np.ix_(np.r_[0, R_IDX], np.r_[0, R_IDX])])
    rots += _rotation_in_plane(Vr[:, -1], Vr[:, -2])
    cands = []
    for R in rots:
        cands += symmetric_candidates(R, t_star)
    return cands
