"""A second minimum of the geometric cost within noise: the refined pose is not determined.

At small baselines the Sampson cost (local/sampson.py) over the translation direction can have
several basins within noise of each other, each sharp: the Gauss-Newton covariance of the published
minimum then describes that basin only and excludes a pose the data fit as well (docs/robust.md,
"A second basin within noise"). After the refinement, basin_minima() refines to convergence, on the
refinement's support, the starts that can reach another basin: the three eigenvectors of
M(R) = sum w m m^T, m = f1 x R f2 (seed eq. 1-2) at the certified and at the refined rotation (only
where t is weakly determined, lambda_2 / lambda_1 < TRANSLATION_START_RATIO, the refinement's own gate)
and any extra hypotheses (the consensus' model). A minimum competes with the published pose when

- the data cannot reject it: its robust cost is at most chi2_5(LR_LEVEL) sigma^2 above the published
  one (the likelihood-ratio test of a simple hypothesis on the 5 pose dof; sigma^2 = sum e^2 / (n - 5)
  of the published fit),
- the local covariance excludes it: every one of its 4 symmetric copies (seed eq. 21) lies beyond
  the chi2_5(COVERED_LEVEL) (3 sigma) region of the published pose in the 5 tangent coordinates (the
  Gauss-Newton / sandwich covariance at the optimum; the published one widens it along flat
  profiles, local.covariance.profile_widened, so this test is the stricter of the two),
- it is physically possible: it has at least MIN_CHEIRALITY_RATIO as many pairs not known to lie
  behind a camera as the published pose (the planar test's 90% rule, degeneracy/planar.py), where a
  pair counts against a pose only when its parallax exceeds PARALLAX_SIGMAS noise levels
  (geometry.cheirality.determined_behind): where this test runs t is weakly determined, and the depth
  sign of a low-parallax pair is noise (the minimum nearer the truth can have fewer pairs in front
  than the published one), while at a real parallax a pair behind the cameras is evidence.

Any such minimum makes the result `ambiguous`; the lowest-cost one is returned. When its cost is below
the published one (the refinement screens its starts for a few iterations and can keep the higher of
two close minima) and it puts no more pairs known to lie behind a camera, the caller publishes it
instead and tests the other minima, the former pose among them, against it: a former pose the data
reject (more than chi2_5(LR_LEVEL) sigma^2 above) is no alternative. A lower minimum with more pairs
known to be behind stays the alternative of the published pose (negative delta_sigma2).
"""
from __future__ import annotations

import numpy as np
import scipy.stats

from relpose_ros import linalg
from relpose_ros.compiled import geometry as compiled_geometry
from relpose_ros.geometry.cheirality import determined_behind
from relpose_ros.local.covariance import tangent_covariance
from relpose_ros.local.refinement import TRANSLATION_START_RATIO, translation_starts
from relpose_ros.local.sampson import (MIN_PAIRS, SAME_START_DEG, distinct_starts, pick_cheirality, refine,
                                      residuals)

LR_LEVEL = 0.99  # the alternative is kept unless the data reject it at 1 %
COVERED_LEVEL = 0.9973  # 3 sigma: a minimum inside this region of the local covariance is covered
MIN_CHEIRALITY_RATIO = 0.9
PARALLAX_SIGMAS = 3.0  # a depth sign is determined when the ray angle exceeds 3 sigma of its noise
MAX_ITERATIONS = 50
TOLERANCE = 1e-6  # relative cost decrease: 1e-4 sigma^2 at a cost of 100 sigma^2, far below the quantiles
_LR_QUANTILE = float(scipy.stats.chi2.ppf(LR_LEVEL, 5))
_COVERED_QUANTILE = float(scipy.stats.chi2.ppf(COVERED_LEVEL, 5))


def basin_starts(f1, f2, R_certified, R, t, weights=None, extra=()) -> list:
    """The starts second_basin() refines: M(R)'s eigenvectors at both rotations where t is weakly
    determined, then the extra hypotheses, without those sharing a basin (E within SAME_START_DEG)
    with each other or with the published (R, t); [] when the gate is closed at both (one basin)."""
    starts = []
    for Rk in (R_certified, R):
        found = translation_starts(f1, f2, Rk, weights, TRANSLATION_START_RATIO)
        starts += found if len(found) > 1 else []
    if not starts:
        return []
    return [(Rk, tk) for i, Rk, tk in distinct_starts([(R, t), *starts, *extra], SAME_START_DEG) if i > 0]


def basin_minima(f1, f2, starts, scale, weights=None, kind: str = "huber", metric: str = "angular") -> list:
    """Each start refined to convergence on the robust Sampson cost at loss scale `scale`:
    [pose_minimum()]."""
    out = []
    for R0, t0 in starts:
        Ra, ta, c, _, _ = refine(f1, f2, R0, t0, scale, weights, kind, metric, MAX_ITERATIONS, TOLERANCE)
        out.append(pose_minimum(f1, f2, Ra, ta, c))
    return out


def pose_minimum(f1, f2, R, t, cost) -> tuple:
    """(R, t, cost) of a converged pose as basin_minima() lists it: the symmetric copy with most pairs in
    front of both cameras."""
    R, t, _ = pick_cheirality(f1, f2, R, t)
    return R, t, float(cost)


def second_basin(f1, f2, R, t, cov, cost, minima, weights=None, metric: str = "angular") -> dict | None:
    """The competing minimum (module docstring) among `minima` (basin_minima()), or None.

    (R, t, cov, cost): the published pose, its 6x6 covariance and its robust cost on these pairs (the
    minima's loss). Returns {"R", "t", "cost", "delta_sigma2" (cost above the published in sigma^2;
    negative when the refinement's screening kept the higher minimum), "mahalanobis2" (squared, 5 dof,
    nearest symmetric copy), "cheirality" (pairs not known to lie behind a camera, alternative / published),
    "behind" (pairs known to lie behind a camera: alternative, published)}."""
    if len(f1) < MIN_PAIRS or not minima:
        return None
    e = residuals(f1, f2, R, t, metric)
    w = np.ones(len(e)) if weights is None else weights
    sigma2 = float(w @ (e * e)) / max(len(e) - 5, 1)
    if sigma2 <= 0.0:
        return None
    # the ray angle's noise, both bearings' sigma: the weighted mean square, not the weights' scale
    min_parallax = PARALLAX_SIGMAS * np.sqrt(2.0 * sigma2 * len(e) / max(float(w.sum()), 1e-300))
    S5_inv = linalg.pinv(tangent_covariance(cov, t))
    behind0 = None
    for Ra, ta, c in sorted(minima, key=lambda m: m[2]):
        delta = (c - cost) / sigma2
        if delta > _LR_QUANTILE:
            break
        m2 = _uncovered(R, t, S5_inv, Ra, ta)
        if m2 is None:  # the usual case: the start converged back into the published basin
            continue
        if behind0 is None:
            behind0 = determined_behind(f1, f2, R, t, min_parallax)
        front0 = len(f1) - behind0
        behind = determined_behind(f1, f2, Ra, ta, min_parallax)
        front = len(f1) - behind
        if front >= MIN_CHEIRALITY_RATIO * front0:
            return {"R": Ra, "t": ta, "cost": c, "delta_sigma2": float(delta), "mahalanobis2": m2,
                    "cheirality": f"{front}/{front0}", "behind": (behind, behind0)}
    return None


def _uncovered(R, t, S5_inv, Ra, ta) -> float | None:
    """The squared 5-dof Mahalanobis distance (inverse covariance S5_inv) from (R, t) of the nearest
    symmetric copy (seed eq. 21) of (Ra, ta) when every copy lies beyond the COVERED_LEVEL region, else
    None (compiled.geometry.uncovered_mahalanobis2)."""
    arrays = (np.ascontiguousarray(a, dtype=float) for a in (R, t, S5_inv, Ra, ta))
    m2 = compiled_geometry.uncovered_mahalanobis2(*arrays, _COVERED_QUANTILE)
    return None if m2 < 0.0 else float(m2)
