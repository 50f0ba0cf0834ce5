"""GNC-TLS on top of the certified solver (ROS-free): solve_relative_pose(..., robust="gnc").

Graduated non-convexity with the truncated-least-squares loss (Yang et al., RA-L 2020, eq. 14):
w_i = 1 if e^2 <= mu/(mu+1) c^2, 0 if e^2 >= (mu+1)/mu c^2, else c sqrt(mu(mu+1))/|e| - mu; mu
starts at c^2/(2 max e^2 - c^2) and grows by 1.4. Every inner weighted solve goes through the user's
method with weights w_i / d_i (d_i = r_alg^2 / e^2 at the previous estimate: IRLS on the angular
error) and is certified or not by its own bound; the final solve is on the inlier set w > 0.5 so the
reported certificate refers to res.inliers like ransac's; the same rotation-only competitor as
ransac's runs on the result (pure rotation). Measured (docs/robust.md): GNC from the
all-pairs start is unreliable here (30% outliers: 1 of 20 within 0.5 deg); prefer ransac.
"""
from __future__ import annotations

import time

import numpy as np

from .problem_data import Problem
from .robust import RobustOptions, _finish, _residuals, _solve_subset, rotation_alternative


def tls_weights(e: np.ndarray, c: float, mu: float) -> np.ndarray:
    """GNC-TLS weight update (Yang et al. 2020, eq. 14)."""
    e2, c2 = e * e, c * c
    w = c / np.maximum(e, 1e-300) * np.sqrt(mu * (mu + 1)) - mu
    w = np.where(e2 >= (mu + 1) / mu * c2, 0.0, w)
    return np.clip(np.where(e2 <= mu / (mu + 1) * c2, 1.0, w), 0.0, 1.0)


def run_gnc(problem: Problem, solve, weights=None, opt: RobustOptions = RobustOptions()):
    """GNC-TLS on the angular error; each inner solve uses the user's method with weights
    w_tls,i / d_i (d_i from the previous estimate, so the algebraic objective equals the weighted
    angular one there: IRLS); final solve on w > 0.5 with the user's weights."""
    t0 = time.perf_counter()
    base, c = problem.weights, opt.threshold
    res = solve(problem.f1, problem.f2, weights=weights)
    inner = [res]
    e, d = _residuals(problem, res)
    e_max2 = float(np.max(e * e)) if np.all(np.isfinite(e)) else np.inf
    mu = c * c / (2 * e_max2 - c * c) if np.isfinite(e_max2) and e_max2 > c * c else 0.0
    w = np.ones(problem.num_pairs)
    for _ in range(opt.gnc_max_iterations if mu > 0 else 0):
        w_new = tls_weights(e, c, mu)
        res = solve(problem.f1, problem.f2, weights=base * w_new / d)
        inner.append(res)
        e, d = _residuals(problem, res)
        binary = np.all((w_new < 1e-6) | (w_new > 1 - 1e-6))
        converged = binary and np.max(np.abs(w_new - w)) < 1e-6
        w, mu = w_new, mu * opt.gnc_factor
        if converged:
            break
    mask = (w > 0.5) & (e <= c) if len(inner) > 1 else e <= c
    info = {"robust": "gnc", "threshold_rad": c, "gnc_inner_solves": len(inner),
            "gnc_inner_certified": int(sum(r.certified for r in inner)), "gnc_final_mu": mu}
    alt = rotation_alternative(problem, solve, weights, mask, opt, np.random.default_rng(opt.seed), info)
    if alt is not None:
        return _finish(alt[0], alt[1], t0, info)
    final = res if mask.all() and len(inner) == 1 else _solve_subset(solve, problem, mask, weights)
    return _finish(final, mask, t0, info)
