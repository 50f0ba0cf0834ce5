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
refines again while it changes (at most `rounds`). Final inliers: |e| <= c for the refined pose.
Nothing here is certified: the certificate stays with (R_c, t_c) and the algebraic cost.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros.geometry.residuals import cross_rows
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.local.sampson import MIN_PAIRS, refine_best, residuals

SUPPORT_FACTOR = 3.0  # pairs within 3 thresholds of the model enter the refinement (Huber beyond 1)
DEFAULT_LOSS = "huber"
TRANSLATION_START_RATIO = 100.0  # lambda_2 / lambda_1 of M(R_c) above which t has one basin (docs/accuracy.md)


@dataclass(frozen=True)
class Refinement:
    """Refined pose on the pairs given (masks over them) and how far it moved from the certified one."""

    R: np.ndarray
    t: np.ndarray
    geometric_cost: float  # sum w rho(e^2) over `support` (radians^2 for the angular metric)
    support: np.ndarray  # bool: pairs the refinement used
    inliers: np.ndarray  # bool: |e| <= scale for the refined pose
    rotation_change_deg: float  # certified -> refined
    translation_change_deg: float
    start: int  # 0: certified optimum, 1-2: its other translation basins, 3+: extra hypotheses
    iterations: int


def translation_starts(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, weights=None, max_ratio: float = np.inf):
    """(R, v_k) for the three eigenvectors v_k of M(R) (seed eq. 1), smallest first; only the first
    when lambda_2 / lambda_1 >= max_ratio (t well determined: no second translation basin nearby)."""
    m = cross_rows(f1, f2 @ R.T)
    w = np.ones(len(f1)) if weights is None else weights
    lam, V = np.linalg.eigh((m * w[:, None]).T @ m)
    k = 1 if lam[1] >= max_ratio * max(lam[0], 1e-300) else 3
    return [(R, V[:, j].copy()) for j in range(k)]


def refine_certified(f1: np.ndarray, f2: np.ndarray, R_c: np.ndarray, t_c: np.ndarray, scale: float,
                     weights=None, extra_starts=(), kind: str = DEFAULT_LOSS, metric: str = "angular",
                     rounds: int = 2, max_iter: int = 30,
                     support_factor: float | None = SUPPORT_FACTOR) -> Refinement | None:
    """Refinement stage (module docstring); None if fewer than MIN_PAIRS pairs support the pose.
    support_factor None: every pair with positive weight is used (no support selection)."""
    w = None if weights is None else np.asarray(weights, float)
    cut = np.inf if support_factor is None else support_factor * scale
    support = np.abs(residuals(f1, f2, R_c, t_c, metric)) <= cut
    if w is not None:
        support &= w > 0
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
    e = residuals(f1, f2, fit.R, fit.t, metric)
    return Refinement(fit.R, fit.t, fit.cost, support, np.abs(e) <= scale,
                      rotation_angle_deg(R_c, fit.R), direction_angle_deg(t_c, fit.t), first,
                      fit.iterations)
