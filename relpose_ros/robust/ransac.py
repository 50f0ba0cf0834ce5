"""LO-MSAC consensus on top of the certified solver (ROS-free).

    res = solve_relative_pose(f1, f2, method="auto", robust="ransac")   # or robust="gnc"
    res.inliers                      # bool mask over the input pairs
    verify_certificate(f1, f2, res)  # the certificate refers to the pairs res.inliers selects

Residual: the angular Sampson error e_i (rad) of geometry.residuals.sampson_angular (first-order distance of
both bearings to the epipolar constraint; e ~ N(0, sigma^2) for tangent-plane noise sigma per axis).
Default threshold 2.5e-3 rad (~2 px at f = 800 px, ~4 sigma at sigma = 0.5 px).

ransac: 5-point hypotheses from five_point.five_point_batch (Stewenius' action-matrix form of Nister's
solver, compiled, on the bearings themselves, batched: the first min_iterations samples in one call, then
up to BATCH per call; five_point, OpenCV's solver on one sample, is kept as a reference), MSAC
scoring sum min(e^2, th^2) of all roots of a batch at once (consensus.msac_scores, compiled; the
best of each sample's roots picked on a random 50-pair preview when N > 200), local optimization
(linear non-minimal refit on the consensus set, iterated) on a batch's best when it beats the best
so far, adaptive stopping k = log(1 - p) / log(1 - w^5) checked per batch, seeded RNG.
A rotation-only model (2-point Kabsch, batched likewise, angular threshold 1.7 x the consensus window on
|f1 - R f2|, equal acceptance rate for 2 vs 1 dof) competes (rotation_model.rotation_alternative):
under pure rotation every E = [t]x R fits and an epipolar consensus also admits outliers near
arbitrary epipolar planes, so when its consensus reaches half the epipolar one, the pairs near the
rotation model are solved and the rotation model wins if that solve is classified pure_rotation.
Finally the user's method solves the consensus set (certified or not, exactly as without robust);
its solution re-selects the inliers and the set is re-solved while the MSAC score improves (at most
`reconsensus` = 2 more solves): res.inliers is the set of the returned solve. The consensus set is
the pairs within the noise-scale window of the model (local.refinement.support_window: ~3 sigma of
the noise, between th and 3 th), not within th itself: a threshold near the noise level keeps only
the pairs whose residuals happen to be small, and the degeneracy tests on such a set would see a
noise level several times too low (pure rotations and planes then pass as generic motion).
"""
from __future__ import annotations

import time

import numpy as np

from relpose_ros.geometry.residuals import sampson_angular
from relpose_ros.local.linear import essential_from_data
from relpose_ros.local.refinement import support_window
from relpose_ros.problem import Problem, essential_data_matrix
from relpose_ros.robust.consensus import (BATCH, PREVIEW, draw_samples, finish, iterations_needed,
                                          msac, msac_score, msac_scores, residuals, solve_subset)
from relpose_ros.robust.five_point import five_point_batch
from relpose_ros.robust.options import RobustOptions
from relpose_ros.robust.rotation_model import rotation_alternative
from relpose_ros.robust.support import check_support, support_thresholds


def _local_opt(problem: Problem, E: np.ndarray, th: float, iters: int):
    """LO step: linear non-minimal refit on the consensus set, re-score, repeat while the MSAC
    score drops (the final model comes from the user's solver on the consensus set anyway)."""
    e = sampson_angular(problem.f1, problem.f2, E)
    score = msac(e, th)
    for _ in range(iters):
        mask = e <= th
        if mask.sum() < 8:
            break
        E2 = essential_from_data(essential_data_matrix(problem.f1[mask], problem.f2[mask], np.ones(int(mask.sum()))))
        e2 = sampson_angular(problem.f1, problem.f2, E2)
        s2 = msac(e2, th)
        if s2 >= score:
            break
        E, e, score = E2, e2, s2
    return E, e, score


def ransac_essential(problem: Problem, opt: RobustOptions, rng) -> tuple[np.ndarray, np.ndarray, int]:
    """(E, errors, iterations) of the best LO-MSAC hypothesis.

    Samples are drawn and solved in batches (the first is min_iterations samples, then up
    to BATCH, never beyond the adaptive count): all roots of a batch are scored at once and LO runs
    on the batch's best root when it beats the best so far. A batch completes even when the
    stopping count is reached inside it, so at least as many samples are tried as sequentially."""
    n, th = problem.num_pairs, opt.threshold
    best = (np.inf, None, None)
    k, it = float(opt.max_iterations), 0
    while it < min(k, opt.max_iterations):
        left = int(np.ceil(min(k, opt.max_iterations))) - it
        b = max(1, min(left, opt.min_iterations if it == 0 else BATCH))
        it += b
        idx = draw_samples(rng, n, b, 5)
        Es, valid = five_point_batch(problem.f1[idx], problem.f2[idx])
        if not valid.any():
            continue
        if n > 4 * PREVIEW:  # preemptive: rank each sample's roots on one random preview
            pv = rng.choice(n, PREVIEW, replace=False)
            sp = np.full((b, 10), np.inf)
            sp[valid] = msac_scores(problem.f1[pv], problem.f2[pv], Es[valid], th)
            keep = np.isfinite(sp.min(axis=1))
            H = Es[np.arange(b), np.argmin(sp, axis=1)][keep]
        else:
            H = Es[valid]
        scores = msac_scores(problem.f1, problem.f2, H, th)
        j = int(np.argmin(scores))
        if scores[j] < best[0]:
            E, e, sc = _local_opt(problem, H[j], th, opt.lo_iterations)
            best = (sc, E, e)
            w = float(np.mean(e <= th))
            k = max(opt.min_iterations, iterations_needed(w, 5, opt.confidence))
    return best[1], best[2], it


def run_ransac(problem: Problem, solve, weights=None, opt: RobustOptions | None = None):
    """LO-MSAC + rotation-only competitor + the user's solver on the consensus set."""
    opt = opt or RobustOptions()
    t0 = time.perf_counter()
    rng = np.random.default_rng(opt.seed)
    n = problem.num_pairs
    if n < 5:
        return finish(solve(problem.f1, problem.f2, weights=weights), np.ones(n, bool), t0,
                       {"robust": "ransac", "robust_note": "fewer than 5 pairs: no sampling"})
    solve = _memoized(solve)  # the rotation competitor and the consensus often solve the same pairs
    E, e, iters = ransac_essential(problem, opt, rng)
    e = np.full(n, np.inf) if e is None else e
    window = support_window(e, opt.threshold)
    mask_e = e <= window
    info = {"robust": "ransac", "ransac_iterations": iters, "threshold_rad": opt.threshold,
            "consensus_window_rad": window, "epipolar_consensus": int(mask_e.sum())}
    alt = rotation_alternative(problem, solve, weights, mask_e, window, opt, rng, info)
    if alt is not None:
        res, mask = alt
    else:
        res, mask, rounds = _reconsensus(problem, solve, weights, mask_e, opt)
        info.update(consensus_model="essential", reconsensus_rounds=rounds)
    n_tests = 10 * iters + info.get("rotation_iterations", 0)  # up to 10 five-point roots per sample
    info.update(support_tests=n_tests, consensus_E=E)  # for a later stage (refinement, support test)
    res = check_support(problem, res, n_tests, support_thresholds(opt.threshold, window, opt.rotation_threshold_factor),
                        rng)
    return finish(res, mask, t0, info)


def _memoized(solve):
    """solve with a memo on its exact input (the solvers are deterministic): the same pairs are
    solved once per robust solve."""
    memo = {}

    def call(f1, f2, weights=None):
        key = (f1.tobytes(), f2.tobytes(), None if weights is None else weights.tobytes())
        if key not in memo:
            memo[key] = solve(f1, f2, weights=weights)
        return memo[key]

    return call


def _reconsensus(problem: Problem, solve, weights, mask: np.ndarray, opt: RobustOptions):
    """Solve the consensus set; re-select inliers with that solution and re-solve while the MSAC
    score improves (at most opt.reconsensus solves more). Returns (result, its mask, rounds)."""
    res = solve_subset(solve, problem, mask, weights)
    if opt.reconsensus == 0:  # the refinement re-selects the inliers instead (core._options)
        return res, mask, 0
    score = msac_score(problem, res, opt.threshold)
    for k in range(opt.reconsensus):
        e = residuals(problem, res)[0]
        new = e <= support_window(e, opt.threshold)
        if np.array_equal(new, mask) or new.sum() < 5:
            return res, mask, k
        res2 = solve_subset(solve, problem, new, weights)
        s2 = msac_score(problem, res2, opt.threshold)
        if not s2 < score:
            return res, mask, k
        res, mask, score = res2, new, s2
    return res, mask, opt.reconsensus
