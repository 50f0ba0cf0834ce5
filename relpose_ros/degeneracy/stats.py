"""Model-selection statistics shared by the degeneracy tests: F quantiles, per-dof cost ratios."""
from __future__ import annotations

from functools import lru_cache

import scipy.stats

from relpose_ros.problem import Problem

ALPHA = 1e-2  # significance of the parallax / plane tests
SIGMA_FLOOR = 1e-9  # rad: noise floor so noise-free data does not divide by zero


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
