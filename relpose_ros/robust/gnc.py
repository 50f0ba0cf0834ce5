"""GNC-TLS on top of the certified solver (ROS-free): solve_relative_pose(..., robust="gnc").

Graduated non-convexity with the truncated-least-squares loss (Yang et al., RA-L 2020, eq. 14):
w_i = 1 if e^2 <= mu/(mu+1) c^2, 0 if e^2 >= (mu+1)/mu c^2, else c sqrt(mu(mu+1))/|e| - mu, mu
growing by opt.gnc_factor until the weights are binary and stable. Every inner weighted solve goes
through the user's method with weights w_i / d_i (d_i = r_alg^2 / e^2 at the previous estimate: IRLS
on the angular error) and is certified or not by its own bound; the final solve is on the inlier set
w > 0.5 and e <= c so the reported certificate refers to res.inliers like ransac's; the same
rotation-only competitor as ransac's runs on the result (pure rotation).

Start (docs/robust.md, "gnc"): the textbook GNC start -- all-pairs estimate, mu0 = c^2/(2 max e^2 - c^2)
-- fails here: at mu0 the surrogate is L1 on the angular error, whose minimum is pulled degrees away by
outliers (their residuals are bounded by the field of view, so each keeps a constant pull, mostly
along the weakly constrained rotation/translation coupling); even started from the fit on the true
inliers that schedule often ends far from it (docs/robust.md). So GNC starts
from the better (lower TLS cost) of the all-pairs solve and a weighted solve on the consensus of a
seeded 5-point MSAC sample search (ransac.ransac_essential), with mu0 from the start's median residual
(cutoff sqrt(2) median e instead of sqrt(2) max e): the annealing then only has to refine.
start="allpairs" with mu0_quantile=1.0 is the textbook variant (kept for comparison).
"""
from __future__ import annotations

import time

import numpy as np

from relpose_ros.problem import Problem
from relpose_ros.robust.consensus import finish, residuals, solve_subset
from relpose_ros.robust.options import RobustOptions
from relpose_ros.robust.ransac import ransac_essential
from relpose_ros.robust.rotation_model import rotation_alternative


WEIGHT_EPS = 1e-12


def tls_weights(e: np.ndarray, c: float, mu: float) -> np.ndarray:
    """GNC-TLS weight update (Yang et al. 2020, eq. 14). Weights below WEIGHT_EPS are set to 0:
    they carry nothing, and they keep the inner solves' weights inside problem.WEIGHT_RANGE."""
    e2, c2 = e * e, c * c
    w = c / np.maximum(e, 1e-300) * np.sqrt(mu * (mu + 1)) - mu
    w = np.where(e2 >= (mu + 1) / mu * c2, 0.0, w)
    w = np.clip(np.where(e2 <= mu / (mu + 1) * c2, 1.0, w), 0.0, 1.0)
    return np.where(w < WEIGHT_EPS, 0.0, w)


def tls_cost(e: np.ndarray, c: float, weights: np.ndarray) -> float:
    """Weighted truncated-least-squares cost sum w_i min(e_i^2, c^2) (inf for a failed solve)."""
    return float(np.sum(weights * np.minimum(e * e, c * c))) if np.all(np.isfinite(e)) else np.inf


def initial_mu(e: np.ndarray, c: float, quantile: float) -> float:
    """mu0 = c^2 / (2 q^2 - c^2), q the quantile of the start's residuals (1.0: max, the paper's
    convexity bound); when q^2 <= c^2 the start already fits that fraction: mu0 = 1."""
    q2 = float(np.quantile(e, quantile)) ** 2 if np.all(np.isfinite(e)) else np.inf
    if not np.isfinite(q2):
        return 0.0
    return c * c / (2 * q2 - c * c) if q2 > c * c else 1.0


def run_gnc(problem: Problem, solve, weights=None, opt: RobustOptions | None = None,
            start: str = "consensus", mu0_quantile: float = 0.5):
    """GNC-TLS on the angular error; each inner solve uses the user's method with weights
    base_i w_tls,i / d_i (d_i from the previous estimate: IRLS); final solve on w > 0.5 and e <= c
    with the user's weights. start: "consensus" (default, see module doc) or "allpairs"."""
    opt = opt or RobustOptions()
    if start not in ("consensus", "allpairs"):
        raise ValueError(f"unknown gnc start {start!r}; expected 'consensus' or 'allpairs'")
    t0 = time.perf_counter()
    base, c, n = problem.weights, opt.threshold, problem.num_pairs
    rng = np.random.default_rng(opt.seed)
    res = solve(problem.f1, problem.f2, weights=weights)
    inner = [res]
    e, d = residuals(problem, res)
    info = {"robust": "gnc", "threshold_rad": c, "gnc_start": "allpairs"}
    if start == "consensus" and n >= 5:
        _, e_s, iters = ransac_essential(problem, opt, rng)
        info["gnc_start_samples"] = iters
        if e_s is not None and np.count_nonzero(e_s <= c) >= 5:
            res_s = solve(problem.f1, problem.f2, weights=base * (e_s <= c))
            inner.append(res_s)
            e2, d2 = residuals(problem, res_s)
            if tls_cost(e2, c, base) < tls_cost(e, c, base):
                res, e, d, info["gnc_start"] = res_s, e2, d2, "consensus"
    mu = initial_mu(e, c, mu0_quantile)
    info["gnc_initial_mu"] = mu
    w, rounds = np.ones(n), 0
    for _ in range(opt.gnc_max_iterations if mu > 0 else 0):
        w_new = tls_weights(e, c, mu)
        res = solve(problem.f1, problem.f2, weights=base * w_new / d)
        inner.append(res)
        rounds += 1
        e, d = residuals(problem, res)
        binary = np.all((w_new < 1e-6) | (w_new > 1 - 1e-6))
        converged = binary and np.max(np.abs(w_new - w)) < 1e-6
        w, mu = w_new, mu * opt.gnc_factor
        if converged:
            break
    mask = (w > 0.5) & (e <= c) if rounds else e <= c
    info.update(gnc_rounds=rounds, gnc_inner_solves=len(inner),
                gnc_inner_certified=int(sum(r.certified for r in inner)), gnc_final_mu=mu)
    alt = rotation_alternative(problem, solve, weights, mask, c, opt, rng, info)
    if alt is not None:
        return finish(alt[0], alt[1], t0, info)
    final = solve_subset(solve, problem, mask, weights)
    return finish(final, mask, t0, info)
