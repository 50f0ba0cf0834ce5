"""Is a consensus statistically significant? An a-contrario test with a permutation null.

A consensus of k inliers among n pairs at threshold th is meaningful when random correspondences
would almost never produce it (Moisan and Stival, IJCV 2004, ORSA; Moisan, Moulon, Monasse, IPOL
2012): NFA = n_tests * C(k, m) * P[Binomial(n - m, p) >= k - m] <= EPSILON, with n_tests the
number of models the search tried, m = 5 the pairs a minimal sample fits exactly (they are inliers
by construction, and C(k, m) counts which of the k could have been the sample), and p the
probability that an unrelated pair is an inlier of the final model. p is estimated for THESE
bearings: each view's bearings are kept and the pairing is shuffled (a few seeded random cycles, so
that no pair keeps its own partner), which keeps the field of view and feature layout of both images
and breaks every true correspondence; the upper 2-sigma bound of that fraction is used, so the test
errs towards "not significant". The test runs at the user's threshold and at the consensus window
(support_thresholds), the smaller NFA counting twice. A result that fails gets status no_consensus
(no pose to fuse).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.special

from relpose_ros.compiled.scoring import permuted_inliers
from relpose_ros.geometry.essential import essential
from relpose_ros.geometry.residuals import rotation_sq
from relpose_ros.problem import Problem
from relpose_ros.result import RelPoseResult

EPSILON = 1e-3  # bound on the expected number of meaningless consensus sets accepted per input
PERMUTATIONS = 4


def random_cycle(n: int, rng) -> np.ndarray:
    """A uniformly random n-cycle (a permutation without fixed points): a plain shuffle keeps ~1 pair
    on its own partner, a true correspondence, which at n = 30 alone adds ~2% to the null rate."""
    order = rng.permutation(n)
    perm = np.empty(n, dtype=np.int64)
    if n == 0:
        return perm
    perm[order[:-1]] = order[1:]  # each element maps to the next one in the shuffled order
    perm[order[-1]] = order[0]
    return perm


def null_inlier_probability(problem: Problem, count_inliers, perms: np.ndarray) -> float:
    """Upper 2-sigma bound of the inlier fraction of shuffled pairs (f1_i, f2_pi(i)), pi the rows of
    perms; count_inliers (model_inlier_counter) counts the inliers of each pairing row."""
    n = problem.num_pairs
    hits = int(count_inliers(perms).sum())
    m = n * perms.shape[0]
    p = hits / m
    return float(min(1.0, p + 2.0 * np.sqrt(max(p * (1 - p), 1.0 / m) / m)))


SAMPLE = 5  # pairs of a minimal (five-point) sample


def log_binomial_tail(k: int, n: int, p: float) -> float:
    """ln P[Binomial(n, p) >= k]: scipy's bdtrc where it does not underflow, else the log-sum-exp
    of the terms (the tail is then far below 1e-280 and its first terms dominate)."""
    if k <= 0:
        return 0.0
    if k > n or p <= 0.0:
        return -math.inf
    if p >= 1.0:
        return 0.0
    sf = float(scipy.special.bdtrc(k - 1, n, p))
    if sf > 1e-280:
        return math.log(sf)
    j = np.arange(k, n + 1)
    terms = (math.lgamma(n + 1) - scipy.special.gammaln(j + 1) - scipy.special.gammaln(n - j + 1)
             + j * math.log(p) + (n - j) * math.log1p(-p))
    top = float(terms.max())
    return top + math.log(float(np.exp(terms - top).sum()))


def log10_nfa(k: int, n: int, p: float, n_tests: float, m: int = SAMPLE) -> float:
    """log10 of n_tests * C(k, m) * P[Binomial(n - m, p) >= k - m] (0 tail when k <= m)."""
    if k <= m:
        return float(np.log10(max(n_tests, 1.0)))
    choose = math.lgamma(k + 1) - math.lgamma(m + 1) - math.lgamma(k - m + 1)
    return float(math.log10(max(n_tests, 1.0)) + (choose + log_binomial_tail(k - m, n - m, p)) / math.log(10.0))


def model_inlier_counter(problem: Problem, res: RelPoseResult, threshold: float, rotation_threshold: float):
    """count(perms) -> (k,) inliers of the result's model (rotation-only for pure_rotation) among the
    pairs (f1_i, f2_perms[r, i]) of each row r (the identity row: the model's own inliers)."""
    f1, f2 = (np.ascontiguousarray(a, dtype=float) for a in (problem.f1, problem.f2))
    if res.status == "pure_rotation":
        return lambda perms: np.array([np.count_nonzero(rotation_sq(f1, f2[p], res.R) <= rotation_threshold ** 2)
                                       for p in perms])
    E = np.ascontiguousarray(essential(res.R, res.t), dtype=float)
    return lambda perms: permuted_inliers(f1, f2, perms, E, threshold)


def support_thresholds(threshold: float, window: float, rotation_factor: float) -> tuple:
    """(epipolar, rotation-only) thresholds the support test tries: the user's threshold and, when
    wider, the consensus window (~3 sigma of the noise): with a threshold near the noise level only
    part of the inliers lie within it."""
    ths = (threshold,) if not window > threshold else (threshold, window)
    return tuple((th, th * rotation_factor) for th in ths)


def check_support(problem: Problem, res: RelPoseResult, n_tests: float, thresholds: tuple, rng) -> RelPoseResult:
    """res with info["support_log10_nfa"]; relabelled no_consensus (never certified) when the
    consensus of its model is not meaningful at EPSILON at any of the thresholds (support_thresholds:
    the pairs within each, as for the null; the NFA is the smallest over them, times their number,
    as in AC-RANSAC's search over thresholds)."""
    if res.R is None or res.t is None:
        return res
    perms = np.stack([random_cycle(problem.num_pairs, rng) for _ in range(PERMUTATIONS)])
    best = None
    for th, rot_th in thresholds:
        count_inliers = model_inlier_counter(problem, res, th, rot_th)
        p = null_inlier_probability(problem, count_inliers, perms)
        k = int(count_inliers(np.arange(problem.num_pairs)[None])[0])
        lnfa = log10_nfa(k, problem.num_pairs, p, n_tests * len(thresholds))
        if best is None or lnfa < best[0]:
            best = (lnfa, p, k, th)
    lnfa, p, k, th = best
    info = dict(res.info, support_log10_nfa=lnfa, support_null_probability=p, support_threshold_rad=th)
    if lnfa <= np.log10(EPSILON):
        return dataclasses.replace(res, info=info)
    info["degeneracy"] = (f"consensus of {k}/{problem.num_pairs} is not significant "
                          f"(NFA 10^{lnfa:.1f} > {EPSILON:g})")
    return dataclasses.replace(res, certified=False, status="no_consensus", info=info)
