"""The rotation-only competitor of the epipolar consensus (pure rotation): 2-point Kabsch MSAC."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import rotation as compiled_rotation
from relpose_ros.problem import Problem
from relpose_ros.robust.consensus import BATCH, draw_samples, iterations_needed, solve_subset
from relpose_ros.robust.options import RobustOptions


def ransac_rotation(problem: Problem, opt: RobustOptions, rng, iterations: int,
                    window: float) -> tuple[np.ndarray, int]:
    """(inlier mask, samples drawn) of the best 2-point rotation-only MSAC (threshold
    rotation_threshold_factor * window on |f1 - R f2|, window the epipolar consensus' cut).
    Batched like ransac_essential; each batch is one compiled call (compiled.rotation.msac_batch:
    the samples' Kabsch rotations, their scores, the best one refitted on its consensus)."""
    n = problem.num_pairs
    th = window * opt.rotation_threshold_factor
    f1, f2, w = (np.ascontiguousarray(a, dtype=float) for a in (problem.f1, problem.f2, problem.weights))
    best, best_mask = np.inf, np.zeros(n, bool)
    k, it = float(iterations), 0
    while it < min(k, iterations):
        left = int(np.ceil(min(k, iterations))) - it
        b = max(1, min(left, opt.min_iterations if it == 0 else BATCH))
        it += b
        improved, best, mask = compiled_rotation.msac_batch(f1, f2, w, draw_samples(rng, n, b, 2), th * th, best)
        if improved:  # the batch's best, refitted on its consensus (LO)
            best_mask = mask
            k = max(opt.min_iterations, iterations_needed(float(best_mask.mean()), 2, opt.confidence))
    return best_mask, it


def rotation_alternative(problem: Problem, solve, weights, mask_e: np.ndarray, window: float,
                         opt: RobustOptions, rng, info: dict):
    """(result, mask) of the rotation-only consensus when it reaches rotation_ratio of the epipolar
    one (mask_e: |e| <= window) and its solve is classified pure_rotation, else None. Only then can
    the parallax test run on a set free of the outliers an arbitrary E = [t]x R admits. Both
    consensus sets are taken at ~3 sigma of the noise (window: the epipolar one's; for the
    rotation model's 2-dof residual with twice the variance, rotation_threshold_factor x window
    keeps the same share of the inliers) so that they compare like with like. Updates info."""
    # enough 2-point samples to find a model of that size with the requested confidence
    w_needed = opt.rotation_ratio * float(mask_e.mean())
    k_rot = min(opt.max_iterations, iterations_needed(w_needed, 2, opt.confidence) if w_needed > 0 else 1)
    mask_r, it = ransac_rotation(problem, opt, rng, int(max(opt.min_iterations, np.ceil(k_rot))), window)
    info.update(rotation_consensus=int(mask_r.sum()), rotation_iterations=it, consensus_model="essential")
    if not (mask_r.sum() >= opt.rotation_ratio * mask_e.sum() and mask_r.sum() > 0):
        return None
    res = solve_subset(solve, problem, mask_r, weights)
    if res.status == "pure_rotation" or mask_e.sum() == 0:
        info["consensus_model"] = "rotation"
        return res, mask_r
    return None
