"""Planar scenes: does a homography explain the data, and does it give a second valid pose?

A plane explains the data when the same F test as the pure-rotation one, with a homography (8 fitted
dof), does not reject it; its twofold decomposition then gives a second physically valid (R, t)
whose refined cost can be statistically equal to the optimum (the twisted pair).
"""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.degeneracy.stats import ALPHA, f_quantile, f_ratio, positive_pairs
from relpose_ros.geometry.cheirality import cheirality_count
from relpose_ros.geometry.essential import symmetric_candidates
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import Problem


def homography_dlt(CE: np.ndarray) -> np.ndarray:
    """H with f1 ~ H f2 (weighted DLT on unit bearings, rows of f1 x (H f2) = 0) from the 9x9 normal
    matrix sum_i w_i [f1_i]x^T [f1_i]x (x) f2_i f2_i^T = I (x) G2 - sum w (f1 (x) f2)(f1 (x) f2)^T,
    G2 = sum w f2 f2^T. Both come from the essential data matrix C_E = sum w (f2 (x) f1)(f2 (x) f1)^T:
    the second term is C_E with the Kronecker factors swapped, G2 its partial trace over f1 (|f1| = 1).
    O(1) given C_E (compiled.degeneracy.homography_dlt)."""
    return compiled_degeneracy.homography_dlt(np.ascontiguousarray(CE, dtype=float))


def planar_test(problem: Problem, s_epi: float, alpha: float = ALPHA, homography: tuple | None = None) -> dict:
    """Same F test with a homography (8 fitted dof); homography: (H, its cost) if already computed."""
    n = problem.num_effective
    if n < 9:
        return {"planar": False}
    if homography is None:
        f1, f2, w = positive_pairs(problem)
        H = homography_dlt(problem.essential_data)
        s_h = compiled_degeneracy.homography_cost(f1, f2, w, H)  # sum w |f1 - normalize(H f2)|^2
    else:
        H, s_h = homography
    F = f_ratio(s_h, 2.0 * (2 * n - 8), s_epi, n - 5, problem.weight_unit)
    q = f_quantile(1 - alpha, 2 * n - 8, n - 5)
    return {"H": H, "planar_F": F, "planar_F_threshold": q, "planar": bool(F <= q)}


def second_minimum(problem: Problem, R: np.ndarray, t: np.ndarray, H: np.ndarray) -> dict:
    """The twisted pair of a plane: refine the homography's decompositions to local minima of the
    cost; a distinct one (>= 1 deg from every symmetric copy of (R, t)) that is physically valid
    (at least 90% as many pairs in front of both cameras) makes the pose ambiguous. No cost test
    decides between the two: once a homography explains the data, their costs differ by more than
    the pose's own noise in either direction (docs/robust.md, "Planar scenes"). Returns the test's
    figures and the alternative pose (cheirality-chosen)."""
    import cv2

    front0 = cheirality_count(problem.f1, problem.f2, R, t)
    _, Rs, ts, _ = cv2.decomposeHomographyMat(H / np.cbrt(np.linalg.det(H) or 1.0), np.eye(3))
    best = None
    for Rh, th in zip(Rs, ts):
        th = th.ravel()
        if np.linalg.norm(th) < 1e-12:
            continue
        R2, t2, _ = refine_lm_essential(problem.essential_data, Rh, th)  # X1 = Rh X2 + th d
        sep = min(rotation_angle_deg(Rk, R2) for Rk, _ in symmetric_candidates(R, t))
        if sep < 1.0:
            continue  # the same minimum (or one of its symmetric copies)
        front, (R2, t2) = max((cheirality_count(problem.f1, problem.f2, Rk, tk), (Rk, tk))
                              for Rk, tk in symmetric_candidates(R2, t2))
        if front >= 0.9 * front0 and (best is None or front > best[0]):
            best = (front, R2, t2, sep)
    if best is None:
        return {"ambiguous": False}
    front, R2, t2, sep = best
    return {"ambiguous": True, "cheirality": front0, "second_minimum_cheirality": front,
            "second_minimum_rotation_deg": sep, "alternative": (R2, t2)}
