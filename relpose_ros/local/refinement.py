"""The refinement stage after the certificate: certified algebraic optimum -> geometric optimum.

Stage of the pipeline (consensus -> certified solve -> refine): given the certified optimum
(R_c, t_c) of the algebraic cost on a pair set and the inlier scale c (the consensus threshold in
radians, threshold_px / focal_px with a focal length), minimize the robust Sampson cost of
local/sampson.py on the pairs the certified pose supports (|e| <= SUPPORT_FACTOR c), from

- the certified optimum (its four symmetric solutions share E up to sign: one start),
- the same rotation with the other two eigenvectors of M(R_c) = sum w m m^T, m = f1 x R_c f2
  (seed eq. 1-2) as translation: at small baselines the algebraic and the geometric minima can sit
  in different translation basins, and these are the algebraic cost's stationary directions at R_c
  (only when lambda_2 / lambda_1 of M(R_c) < TRANSLATION_START_RATIO, i.e. t is weakly determined),
- any extra hypotheses (e.g. the consensus' best model),

keeps the lowest geometric cost, then cheirality; re-selects the support from the refined pose and
refines again while it changes (at most `rounds`). Then the deletion test: a pair the fit leans on
(leverage h_i above TESTED_LEVERAGE x the mean 5 / n; for the others the window already is the test)
stays in the support only if the fit without it also predicts it within the window,
|e_i| / (1 - h_i) <= SUPPORT_FACTOR s (the first-order leave-one-out residual, Cook and Weisberg,
*Residuals and Influence in Regression*, 1982); pairs that fail are dropped and the pose refitted (at most
PRUNE_ROUNDS times). At small baselines the inliers' parallax is a few pixels and a mismatch that
happens to lie near its epipolar line (hundreds of pixels of parallax) fixes t on its own: its own
residual is then ~0 and h_i ~ 1, so the window cannot see it, its deletion residual can; a pair
whose leverage is above max(MAX_LEVERAGE, LEVERAGE_RATIO x 5 / n) is dropped as well: the others
cannot check it, and kept it makes the covariance claim the direction it fixes (docs/accuracy.md).
Final inliers: |e| <= c for the refined pose.

Loss scale and support window follow the noise, not the threshold alone: s = 1.4826 x the median
|e| of the pairs within SUPPORT_FACTOR c of the certified pose (the MAD scale, robust to the outliers
in that window), clipped to [c / SUPPORT_FACTOR, c]; the support is |e| <= SUPPORT_FACTOR s (3 sigma)
and the loss Huber at LOSS_FACTOR s (2 sigma: nearly efficient on Gaussian inliers, bounded influence
for the outliers inside the window). A threshold c near the noise level gives the window 3c; a
threshold that is already a 3-sigma cut (c = 3 px at 1 px noise) keeps the window at ~3 sigma instead
of 9 sigma, which let outliers in (docs/accuracy.md).
Nothing here is certified: the certificate stays with (R_c, t_c) and the algebraic cost.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros import linalg
from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.local.covariance import leverages
from relpose_ros.local.sampson import MIN_PAIRS, loss, refine_best, residuals, residuals_and_jacobian

SUPPORT_FACTOR = 3.0  # pairs within 3 noise scales of the model enter the refinement
LOSS_FACTOR = 2.0  # Huber at 2 noise scales (module docstring)
DEFAULT_LOSS = "huber"
MAX_LEVERAGE = 0.5  # h above this (and above LEVERAGE_RATIO x the mean 5 / n): not verifiable by the others
LEVERAGE_RATIO = 3.0
TESTED_LEVERAGE = 2.0  # the deletion test runs on pairs above 2x the mean leverage; below, |e| / (1 - h) ~ |e|
PRUNE_ROUNDS = 2  # deletion tests (each followed by a refit) after the support re-selection
TRANSLATION_START_RATIO = 100.0  # lambda_2 / lambda_1 of M(R_c) above which t has one basin (docs/accuracy.md)


@dataclass(frozen=True)
class Refinement:
    """Refined pose on the pairs given (masks over them) and how far it moved from the certified one."""

    R: np.ndarray
    t: np.ndarray
    geometric_cost: float  # sum w rho(e^2) over `support` (radians^2 for the angular metric)
    scale: float  # the loss scale used (LOSS_FACTOR x the noise scale; c without support selection)
    support: np.ndarray  # bool: pairs the refinement used
    inliers: np.ndarray  # bool: |e| <= scale for the refined pose
    rotation_change_deg: float  # certified -> refined
    translation_change_deg: float
    start: int  # 0: certified optimum, 1-2: its other translation basins, 3+: extra hypotheses
    iterations: int


def translation_starts(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, weights=None, max_ratio: float = np.inf):
    """(R, v_k) for the three eigenvectors v_k of M(R) (seed eq. 1), smallest first; only the first
    when lambda_2 / lambda_1 >= max_ratio (t well determined: no second translation basin nearby).

    M is summed from the bearings (compiled/degeneracy.m_from_pairs), not taken as L^T C_E L: the
    refinement's support subset has no C_E, and L^T C_E L cancels O(1) terms down to entries of the
    size of the squared residuals (docs/accuracy.md, "Translation starts: M(R) from the bearings")."""
    w = np.ones(len(f1)) if weights is None else np.ascontiguousarray(weights, dtype=float)
    lam, V = linalg.eigh(compiled_degeneracy.m_from_pairs(np.ascontiguousarray(f1, dtype=float),
                                                          np.ascontiguousarray(f2, dtype=float),
                                                          np.ascontiguousarray(R, dtype=float), w))
    k = 1 if lam[1] >= max_ratio * max(lam[0], 1e-300) else 3
    return [(R, V[:, j].copy()) for j in range(k)]


def noise_scale(abs_residuals: np.ndarray, threshold: float, support_factor: float = SUPPORT_FACTOR) -> float:
    """1.4826 median |e| (the MAD scale of zero-mean residuals) clipped to [threshold / support_factor,
    threshold]; threshold when there are no residuals."""
    if abs_residuals.size == 0:
        return threshold
    return min(max(float(1.4826 * np.median(abs_residuals)), threshold / support_factor), threshold)


def support_window(abs_residuals: np.ndarray, threshold: float, support_factor: float = SUPPORT_FACTOR) -> float:
    """The support cut support_factor x s, s the noise scale (noise_scale) of the residuals within
    support_factor thresholds: the pairs within it are the model's inliers at ~3 sigma of the noise
    (between threshold and support_factor x threshold), whatever the threshold was relative to it."""
    return support_factor * noise_scale(abs_residuals[abs_residuals <= support_factor * threshold], threshold,
                                        support_factor)


def deletion_residuals(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray, scale: float,
                       weights=None, kind: str = DEFAULT_LOSS, metric: str = "angular"):
    """(|e_i| / (1 - h_i), h_i), each (N,): the first-order residual of pair i under the fit without
    it, and the leverage h_i = v_i J_i (J^T V J)^+ J_i^T with the IRLS weights v = w rho'(e^2) of the
    robust cost at scale. The residual is inf where h_i > max(MAX_LEVERAGE, LEVERAGE_RATIO x 5 / N):
    the pair determines more of its own fitted value than all others together (a leverage point;
    the mean leverage is 5 / N, Hoaglin and Welsch, *The hat matrix in regression and ANOVA*, 1978,
    flag 2-3x it), so the others cannot check it and its own residual says nothing."""
    e, J = residuals_and_jacobian(f1, f2, R, t, metric)
    v = loss(e * e, scale, kind)[1] * (1.0 if weights is None else weights)
    h = leverages(J, v)
    cap = max(MAX_LEVERAGE, LEVERAGE_RATIO * 5.0 / len(e))
    return np.where(h <= cap, np.abs(e) / np.maximum(1.0 - h, 1e-9), np.inf), h


def refine_certified(f1: np.ndarray, f2: np.ndarray, R_c: np.ndarray, t_c: np.ndarray, scale: float,
                     weights=None, extra_starts=(), kind: str = DEFAULT_LOSS, metric: str = "angular",
                     rounds: int = 2, max_iter: int = 30,
                     support_factor: float | None = SUPPORT_FACTOR, noise_adaptive: bool = True,
                     prune_rounds: int = PRUNE_ROUNDS) -> Refinement | None:
    """Refinement stage (module docstring); None if fewer than MIN_PAIRS pairs support the pose.
    scale: the inlier threshold c. support_factor None: every pair with positive weight is used and
    the loss scale is c (no support selection, no noise scale). noise_adaptive False: loss scale c on
    |e| <= support_factor c (the threshold-only rule, for comparisons). prune_rounds: deletion tests
    (module docstring; 0: none, for comparisons; none without support selection)."""
    w = None if weights is None else np.asarray(weights, float)
    e0 = np.abs(residuals(f1, f2, R_c, t_c, metric))
    valid = np.ones(len(e0), bool) if w is None else w > 0
    threshold, cut = scale, np.inf
    if support_factor is not None and not noise_adaptive:
        cut = support_factor * threshold
    elif support_factor is not None:
        cut = support_window(e0[valid], threshold, support_factor)
        scale = LOSS_FACTOR * cut / support_factor
    support = (e0 <= cut) & valid
    if support.sum() < MIN_PAIRS:
        return None
    ws = None if w is None else w[support]
    basins = translation_starts(f1[support], f2[support], R_c, ws, TRANSLATION_START_RATIO)[1:]
    starts = [(R_c, t_c)] + basins + list(extra_starts)
    fit, first = None, 0
    for k in range(rounds + 1):
        ws = None if w is None else w[support]
        fit = refine_best(f1[support], f2[support], starts, scale, ws, kind, metric, max_iter)
        first = fit.start if k == 0 else first
        new = np.abs(residuals(f1, f2, fit.R, fit.t, metric)) <= cut
        if w is not None:
            new &= w > 0
        if np.array_equal(new, support) or new.sum() < MIN_PAIRS:
            break
        support, starts = new, [(fit.R, fit.t)]
    for _ in range(prune_rounds if support_factor is not None else 0):
        idx = np.flatnonzero(support)
        ws = None if w is None else w[support]
        d, h = deletion_residuals(f1[support], f2[support], fit.R, fit.t, scale, ws, kind, metric)
        bad = idx[(d > cut) & (h > TESTED_LEVERAGE * 5.0 / idx.size)]
        if bad.size == 0 or idx.size - bad.size < MIN_PAIRS:
            break
        support = support.copy()
        support[bad] = False
        ws = None if w is None else w[support]
        fit = refine_best(f1[support], f2[support], [(fit.R, fit.t)], scale, ws, kind, metric, max_iter)
    e = residuals(f1, f2, fit.R, fit.t, metric)
    return Refinement(fit.R, fit.t, fit.cost, scale, support, np.abs(e) <= threshold,
                      rotation_angle_deg(R_c, fit.R), direction_angle_deg(t_c, fit.t), first,
                      fit.iterations)
