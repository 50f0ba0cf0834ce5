"""Model-selection statistics shared by the degeneracy tests: F quantiles, per-dof cost ratios."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.stats

from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.problem import Problem

ALPHA = 1e-2  # significance of the parallax / plane tests
SIGMA_FLOOR = 1e-9  # rad: noise floor so noise-free data does not divide by zero
CAP_TAIL = 1e-2  # expected number of inlier pairs per set whose term a cap clips
CAP_MARGIN = 10.0  # a set whose every term is clipped still gives F >= this x the threshold
CHI2_1_MEDIAN = float(scipy.stats.chi2.ppf(0.5, 1))


@lru_cache(maxsize=4096)
def f_quantile(p: float, d1: int, d2: int) -> float:
    return float(scipy.stats.f.ppf(p, d1, d2))


def f_ratio(s_model: float, dof_model: float, s_epi: float, dof_epi: float, w_unit: float) -> float:
    """Per-dof ratio of two weighted costs; the noise floor is per unit weight (Problem.weight_unit)."""
    if dof_model <= 0 or dof_epi <= 0:
        return float("nan")
    return (s_model / dof_model) / max(s_epi / dof_epi, w_unit * SIGMA_FLOOR**2)


def positive_pairs(problem: Problem):
    """(f1, f2, w) of the pairs with positive weight (no copies when all are)."""
    w = problem.weights
    if w.min() > 0:
        return problem.f1, problem.f2, w
    keep = w > 0
    return problem.f1[keep], problem.f2[keep], w[keep]


@lru_cache(maxsize=4096)
def tail_caps(m: int, q: float) -> tuple[float, float]:
    """(x_rot, x_epi): the caps of capped_parallax_F in units of the noise variance. Each is the
    chi-square quantile (2 dof for the rotation residual, 1 for the Sampson error) that m inlier
    pairs exceed CAP_TAIL times in all; x_rot is raised where needed so that a set of m pairs with
    every term clipped (parallax far above the noise) still gives F = m x_rot / (2m - 3) >=
    CAP_MARGIN q (at small m the F quantile q is large)."""
    x_rot = max(float(scipy.stats.chi2.isf(CAP_TAIL / m, 2)), CAP_MARGIN * q * (2 * m - 3) / m)
    return x_rot, float(scipy.stats.chi2.isf(CAP_TAIL / m, 1))


def capped_parallax_F(r2: np.ndarray, e2: np.ndarray, w: np.ndarray, q: float, w_unit: float) -> float:
    """The pure-rotation F ratio [S_rot / (2 (2m - 3))] / [S_epi / (m - 5)] with each pair's terms
    clipped at the noise tail (tail_caps; noise variance from the median squared Sampson error):
    one pair far from both models (an outlier left in the set, which an arbitrary epipole of a pure
    rotation can absorb into its Sampson fit) adds at most a few noise units instead of dominating
    S_rot; a parallax spread over many pairs still shows. The noise variance is the median of w e^2
    over the chi-square(1) median, times m / (m - 5) for the 5 fitted dof (as in S_epi / (m - 5)).
    r2 = |f1 - R_o f2|^2, e2 = e^2, q the threshold the caller compares F with."""
    m = int(r2.shape[0])
    if m <= 5:
        return float("nan")
    x_rot, x_epi = tail_caps(m, q)
    s_rot, s_epi = compiled_degeneracy.capped_sums(r2, e2, w, x_rot, x_epi, w_unit * SIGMA_FLOOR**2,
                                                   m / ((m - 5) * CHI2_1_MEDIAN))
    return f_ratio(s_rot, 2.0 * (2 * m - 3), s_epi, m - 5, w_unit)
