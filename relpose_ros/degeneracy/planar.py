"""Planar scenes: does a homography explain the data, and does it give a second valid pose?

A plane explains the data when the same F test as the pure-rotation one, with a homography (8 fitted
dof), does not reject it; its twofold decomposition then gives a second physically valid (R, t)
whose refined cost can be statistically equal to the optimum (the twisted pair).

The pairs a consensus keeps may include a few mismatches that happen to lie near their epipolar
lines: harmless for the epipolar fit, but one transfers hundreds of pixels off under the homography,
drags the (linear) fit with it and alone rejects the plane. So when the test rejects and the pair
farthest off the homography carries at least DOMINANT_SHARE of its cost (a scene with parallax
spreads the cost over many pairs), that pair is set aside if its transfer is beyond any noise
(HOMOGRAPHY_OUTLIER_CHI2 at the epipolar fit's noise level), H refitted and the test repeated, at
most MAX_HOMOGRAPHY_OUTLIERS times, and only while each removal at least halves F: a mismatch's
removal drops F by orders of magnitude, removing one pair of a scene with parallax barely moves it.
"""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.degeneracy.stats import ALPHA, f_quantile, f_ratio, positive_pairs
from relpose_ros.geometry.cheirality import cheirality_count
from relpose_ros.geometry.essential import separation_deg, symmetric_candidates
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import Problem, essential_data_matrix

HOMOGRAPHY_OUTLIER_CHI2 = 18.42  # chi2_2 quantile 1 - 1e-4: a transfer residual beyond 2 sigma^2 x this is no noise
MAX_HOMOGRAPHY_OUTLIERS = 3  # mismatches set aside at most (a consensus holds 0-3 of them, docs/robust.md)
DOMINANT_SHARE = 0.3  # share of the homography cost on one pair above which it is looked at as a mismatch


def homography_dlt(CE: np.ndarray) -> np.ndarray:
    """H with f1 ~ H f2 (weighted DLT on unit bearings, rows of f1 x (H f2) = 0) from the 9x9 normal
    matrix sum_i w_i [f1_i]x^T [f1_i]x (x) f2_i f2_i^T = I (x) G2 - sum w (f1 (x) f2)(f1 (x) f2)^T,
    G2 = sum w f2 f2^T. Both come from the essential data matrix C_E = sum w (f2 (x) f1)(f2 (x) f1)^T:
    the second term is C_E with the Kronecker factors swapped, G2 its partial trace over f1 (|f1| = 1).
    O(1) given C_E (compiled.degeneracy.homography_dlt)."""
    return compiled_degeneracy.homography_dlt(np.ascontiguousarray(CE, dtype=float))


def planar_test(problem: Problem, s_epi: float, alpha: float = ALPHA, homography: tuple | None = None) -> dict:
    """Same F test with a homography (8 fitted dof); homography: (H, its cost, its largest weighted
    term) if already computed.
    When it rejects, repeated without the pairs far off the homography (module docstring)."""
    n = problem.num_effective
    if n < 9:
        return {"planar": False}
    if homography is None:
        H = homography_dlt(problem.essential_data)
        s_h = compiled_degeneracy.homography_cost(*positive_pairs(problem), H)  # sum w |f1 - normalize(H f2)|^2
        h_max = np.inf
    else:
        H, s_h, h_max = homography
    out = _f_test(s_h, s_epi, n, alpha, problem.weight_unit)
    if not out["planar"] and h_max >= DOMINANT_SHARE * s_h:
        out = _without_transfer_outliers(problem, *positive_pairs(problem), H, s_epi, alpha, out["planar_F"]) or out
    return {"H": H, **out}


def _f_test(s_h: float, s_epi: float, n: int, alpha: float, w_unit: float) -> dict:
    F = f_ratio(s_h, 2.0 * (2 * n - 8), s_epi, n - 5, w_unit)
    q = f_quantile(1 - alpha, 2 * n - 8, n - 5)
    return {"planar_F": F, "planar_F_threshold": q, "planar": bool(F <= q)}


def _without_transfer_outliers(problem: Problem, f1, f2, w, H, s_epi: float, alpha: float,
                               F: float) -> dict | None:
    """The F test (F: the rejecting one) after setting aside the pairs far off the homography one at
    a time (module docstring); None when the plane stays rejected."""
    n = len(f1)
    far = 2.0 * s_epi / (w.sum() * (n - 5) / n) * HOMOGRAPHY_OUTLIER_CHI2  # per unit weight
    wr = w * compiled_degeneracy.homography_residuals(f1, f2, H)
    keep, CE = np.ones(n, bool), problem.essential_data
    for k in range(1, min(MAX_HOMOGRAPHY_OUTLIERS, n - 9) + 1):
        j = int(np.argmax(wr))
        if wr[j] <= far * w[j] or wr[j] < DOMINANT_SHARE * wr.sum():
            return None
        keep[j] = False
        CE = CE - essential_data_matrix(f1[j:j + 1], f2[j:j + 1], w[j:j + 1])
        H = homography_dlt(CE)
        wr = np.where(keep, w * compiled_degeneracy.homography_residuals(f1, f2, H), 0.0)
        out = _f_test(float(wr.sum()), s_epi * (n - k) / n, n - k, alpha, problem.weight_unit)
        if out["planar"]:  # s_epi share of the kept pairs: ~ their noise level
            return {**out, "H": H, "homography_outliers": k}
        if out["planar_F"] > 0.5 * F:
            return None
        F = out["planar_F"]
    return None


def second_minimum(problem: Problem, R: np.ndarray, t: np.ndarray, H: np.ndarray) -> dict:
    """The twisted pair of a plane: refine the homography's decompositions to local minima of the
    cost (a decomposition that the algebraic cost carries into the optimum's basin is kept as it is:
    the plane fits it as well, the algebraic cost is no arbiter between the two on a plane); a
    distinct one (>= 1 deg from every symmetric copy of (R, t)) that is physically valid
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
        sep = separation_deg(R, t, R2)
        if sep < 1.0:  # the algebraic cost carried it into the optimum's basin: the decomposition itself
            R2, t2 = Rh, th / np.linalg.norm(th)
            sep = separation_deg(R, t, R2)
        if sep < 1.0:
            continue  # the same pose (or one of its symmetric copies)
        front, (R2, t2) = max(((cheirality_count(problem.f1, problem.f2, Rk, tk), (Rk, tk))
                               for Rk, tk in symmetric_candidates(R2, t2)), key=lambda c: c[0])
        if front >= 0.9 * front0 and (best is None or front > best[0]):
            best = (front, R2, t2, sep)
    if best is None:
        return {"ambiguous": False}
    front, R2, t2, sep = best
    return {"ambiguous": True, "cheirality": front0, "second_minimum_cheirality": front,
            "second_minimum_rotation_deg": sep, "alternative": (R2, t2)}
