"""The rotation-only competitor of the epipolar consensus (pure rotation): 2-point Kabsch MSAC."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import rotation as compiled_rotation
from relpose_ros.geometry.residuals import rotation_sq
from relpose_ros.geometry.so3 import kabsch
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
    """(result, mask) of the rotation-only model when the data are a pure rotation, else None.

    The 2-point rotation consensus mask_r (threshold rotation_threshold_factor x window: for the
    rotation model's 2-dof residual with twice the variance that keeps the share of inliers that
    the window keeps of the epipolar one, mask_e: |e| <= window) is a candidate when it reaches
    rotation_gate of mask_e. Neither set is fit to decide: the rotation set leaves out the pairs
    whose parallax exceeds its threshold (a weak parallax would pass as noise); the epipolar set
    leaves out the pairs far from its model's epipolar lines, which at a small baseline with a poorly
    determined epipole are the pairs with the most parallax, and under pure rotation it also admits
    outliers near arbitrary epipolar planes (every E = [t]x R fits). The solve and its parallax test
    therefore run on all pairs within rotation_outlier_factor x the rotation threshold of the rotation
    model (beyond, parallax is large enough to decide anyway or the pair is an outlier of both
    models). The rotation model wins when that solve is classified pure_rotation. Updates info."""
    # enough 2-point samples to find, with the requested confidence, the rotation consensus of a pure
    # rotation (the epipolar one: every E = [t]x R fits it)
    w_needed = float(mask_e.mean())
    k_rot = min(opt.max_iterations, iterations_needed(w_needed, 2, opt.confidence) if w_needed > 0 else 1)
    mask_r, it = ransac_rotation(problem, opt, rng, int(max(opt.min_iterations, np.ceil(k_rot))), window)
    info.update(rotation_consensus=int(mask_r.sum()), rotation_iterations=it, consensus_model="essential")
    if not (mask_r.sum() >= opt.rotation_gate * mask_e.sum() and mask_r.sum() > 0):
        return None
    R = kabsch(problem.f1[mask_r], problem.f2[mask_r], problem.weights[mask_r])
    far = window * opt.rotation_threshold_factor * opt.rotation_outlier_factor
    mask = rotation_sq(problem.f1, problem.f2, R) <= far * far
    res = solve_subset(solve, problem, mask, weights)
    if res.status == "pure_rotation" or mask_e.sum() == 0:
        info["consensus_model"] = "rotation"
        return res, mask
    return None
