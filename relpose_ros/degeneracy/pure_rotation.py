"""Pure rotation (seed §6, last remark): is the rotation-only model as good as the epipolar one?

With no parallax every t fits, the 4 symmetric solutions (seed eq. 21) collapse in pairs and the
cheirality vote is a coin toss. We test whether the rotation-only model f1_i ~ R f2_i explains the
data as well as the epipolar model does, in noise units estimated from the epipolar fit itself:

    F = [S_rot / (2 (2n - 3))] / [S_epi / (n - 5)],
    S_rot = sum_i w_i |f1_i - R_o f2_i|^2     (2 tangent dof per pair, variance 2 sigma^2 each,
                                                R_o the Kabsch minimizer: 3 fitted dof)
    S_epi = sum_i w_i e_i(R*, t*)^2             (angular Sampson error, 1 dof, variance sigma^2,
                                                5 fitted dof)

Under pure rotation and isotropic bearing noise F ~ F(2n-3, n-5) (approximately); parallax p adds
about p^2 / (4 sigma^2). Each pair's terms enter clipped at the noise tail
(degeneracy.stats.capped_parallax_F), so that one pair far from both models (an outlier left in the
set) cannot pass for parallax. We flag "pure_rotation" when F is below the (1 - alpha) quantile, capped
for small n (docs/robust.md), and still is with S_epi at the least-squares Sampson minimum
(sampson_confirmation) instead of the solver's algebraic optimum. info["m_eig_ratio"] =
lambda_2/lambda_1 of M(R*) (seed eq. 1) is reported, not used (it overlaps between pure rotation
and generic motion at small n).

Rotation-only estimate: R_o = argmin_R sum_i w_i |f1_i - R f2_i|^2 over SO(3), the weighted
orthogonal Procrustes problem, solved exactly by one SVD (Kabsch/Umeyama with the det fix). It is
globally optimal by construction for that chordal cost; it carries no dual certificate and none is
claimed for t.
"""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.degeneracy.stats import ALPHA, capped_parallax_F, f_quantile, positive_pairs
from relpose_ros.geometry.residuals import rotation_sq
from relpose_ros.local.refinement import translation_starts
from relpose_ros.local.sampson import MIN_PAIRS, refine_best
from relpose_ros.problem import Problem

PURE_ROTATION_F_CAP = 10.0  # binds only below n = 10 (the 99% quantile explodes with few dof)
EPIPOLE_EXCLUSION_DEG = 10.0  # pairs this close to an epipole are left out of the Sampson confirmation
OVERFIT_ALLOWANCE = 1.0  # confirmation threshold x (1 + this / sqrt(m)): measured in docs/robust.md


def parallax_test(problem: Problem, R: np.ndarray, t: np.ndarray, alpha: float = ALPHA,
                  sums: tuple | None = None) -> dict:
    """F statistic of the rotation-only model against the epipolar fit (module docstring); the
    sums over the pairs (Kabsch R_o, its cost, the Sampson cost, eig ratio) run in
    compiled.degeneracy.parallax_stats unless given (a fused solve computed them at (R, t))."""
    n = problem.num_effective
    f1, f2, w = positive_pairs(problem)
    R, t = np.ascontiguousarray(R, dtype=float), np.ascontiguousarray(t, dtype=float)
    if sums is None:
        sums = compiled_degeneracy.parallax_stats(f1, f2, w, problem.essential_data, R, t)
    R_o, s_rot, s_epi, ratio = sums
    # capped: with few pairs the noise estimate has n - 5 dof and the 99% quantile explodes; a
    # missed pure rotation returns a meaningless t, so the cap errs towards flagging
    q = min(f_quantile(1 - alpha, 2 * n - 3, n - 5), PURE_ROTATION_F_CAP) if n > 5 else float("nan")
    F = capped_parallax_F(*compiled_degeneracy.parallax_residuals(f1, f2, R_o, R, t), w, q, problem.weight_unit)
    t_fit = None
    if F <= q and n >= MIN_PAIRS:  # confirm on the epipolar model's own (Sampson) optimum
        F, q, t_fit = sampson_confirmation(f1, f2, w, R, t, R_o, problem.weight_unit, alpha, (F, q, None))
    return {"R_rot": R_o, "t_fit": t_fit, "rotation_only_cost": s_rot, "epipolar_sampson_cost": s_epi,
            "parallax_F": F, "parallax_F_threshold": q, "m_eig_ratio": ratio,
            "pure_rotation": bool(F <= q)}


def sampson_confirmation(f1, f2, w, R, t, R_o, w_unit: float, alpha: float, fallback):
    """(F, threshold, t) of the same test with S_epi at the least-squares Sampson minimum (local/sampson.py,
    from (R, t) and from R_o with each eigenvector of M(R_o) as translation), on the pairs more than
    EPIPOLE_EXCLUSION_DEG from the refined epipoles +-t. The algebraic optimum sits higher than the
    epipolar model's best fit at small baselines (a weak parallax then looks like noise); the pairs near
    the epipole carry no parallax, and there the Sampson error fits noise by moving the epipole onto
    them, which would bias the test against pure rotation. Under pure rotation the minimized S_epi still
    sits below its dof count (the epipole is a nonlinear parameter), so the threshold gets the
    empirical allowance (1 + OVERFIT_ALLOWANCE / sqrt(m)). t: that minimum's translation (the
    best-fitting one, reported for a pure rotation). fallback when too few pairs remain."""
    starts = [(R, t)] + translation_starts(f1, f2, R_o, w)
    fit = refine_best(f1, f2, starts, 1.0, w, kind="squared", max_iter=15)
    cos_far = np.cos(np.radians(EPIPOLE_EXCLUSION_DEG))
    keep = (np.abs(f1 @ fit.t) < cos_far) & (np.abs(f2 @ (R_o.T @ fit.t)) < cos_far)
    m = int(keep.sum())
    if m < 10:
        return fallback
    q = min(f_quantile(1 - alpha, 2 * m - 3, m - 5), PURE_ROTATION_F_CAP)
    F = capped_parallax_F(rotation_sq(f1[keep], f2[keep], R_o), fit.residuals[keep] ** 2, w[keep], q, w_unit)
    return F, q * (1.0 + OVERFIT_ALLOWANCE / np.sqrt(m)), fit.t


def m_matrix(problem: Problem, R: np.ndarray) -> np.ndarray:
    """M(R) = sum w m m^T, m_i = f1_i x R f2_i (seed eq. 1), as L^T C_E L: vec([t]x R) = L t with
    L = -[[r_1]x; [r_2]x; [r_3]x] (r_c the columns of R), and t^T M t = e^T C_E e. O(1) given C_E."""
    return compiled_degeneracy.m_matrix(problem.essential_data, np.ascontiguousarray(R, dtype=float))


def least_squares_translation(problem: Problem, R: np.ndarray) -> np.ndarray:
    """The unit t minimizing the epipolar cost at fixed R (smallest eigenvector of M(R), seed eq. 2)."""
    return np.linalg.eigh(m_matrix(problem, R))[1][:, 0]
