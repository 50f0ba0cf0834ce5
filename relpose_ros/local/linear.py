"""Linear (non-minimal) estimates of E: the seed's 8-point baseline and the smallest eigenvector
of the essential data matrix C_E."""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.compiled import geometry as compiled_geometry
from relpose_ros.geometry.cheirality import cheirality_count
from relpose_ros.geometry.essential import W, decompose_essential, project_essential
from relpose_ros.problem import Problem


def _hartley(p: np.ndarray):
    """Similarity T with T p having centroid 0 and mean distance sqrt(2) (homogeneous 2D points)."""
    c = p[:, :2].mean(axis=0)
    d = np.mean(np.linalg.norm(p[:, :2] - c, axis=1))
    s = np.sqrt(2.0) / max(d, 1e-12)
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def essential_hartley(problem: Problem) -> np.ndarray:
    """Hartley-normalized linear estimate of E (f1^T E f2 = 0), projected to the essential manifold."""
    f1, f2, w = problem.f1, problem.f2, np.sqrt(problem.weights)
    if np.all(f1[:, 2] > 1e-3) and np.all(f2[:, 2] > 1e-3):  # image-plane points, Hartley (1997)
        p1, p2 = f1 / f1[:, 2:], f2 / f2[:, 2:]
        T1, T2 = _hartley(p1), _hartley(p2)
    else:  # bearings behind the image plane: unit bearings are already well conditioned
        p1, p2, T1, T2 = f1, f2, np.eye(3), np.eye(3)
    q1, q2 = p1 @ T1.T, p2 @ T2.T
    A = np.einsum("ni,nj->nij", q1, q2).reshape(-1, 9) * w[:, None]  # row-major vec(E): q1^T E q2
    _, _, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < 9)  # thin SVD unless N < 9
    return project_essential(T1.T @ Vt[-1].reshape(3, 3) @ T2)


def pick_by_cheirality(problem: Problem, candidates) -> tuple[np.ndarray, np.ndarray]:
    """Candidate with the most points in front of both cameras (ties: first)."""
    counts = [cheirality_count(problem.f1, problem.f2, R, t) for R, t in candidates]
    return candidates[int(np.argmax(counts))]


def eight_point(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The seed's `8pt` baseline: linear E, essential projection, decomposition + cheirality."""
    return pick_by_cheirality(problem, decompose_essential(essential_hartley(problem)))


def essential_from_data(CE: np.ndarray) -> np.ndarray:
    """argmin e^T C_E e over |e| = 1 (unit bearings need no Hartley normalization), unvec'd
    (column-major) and projected to the essential manifold."""
    _, V = linalg.eigh(CE)
    return project_essential(V[:, 0].reshape(3, 3, order="F"))


def linear_start(CE: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One (R, t) decomposition of essential_from_data (the others have the same cost): the first of
    decompose_essential, compiled (compiled.geometry.linear_start)."""
    return compiled_geometry.linear_start(np.ascontiguousarray(CE, dtype=float), W)
