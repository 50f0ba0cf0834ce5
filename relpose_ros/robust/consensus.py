"""Pieces shared by the consensus estimators: MSAC scores, adaptive sample counts, sampling,
residuals of a result, solving a subset and expressing its result over all pairs."""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from relpose_ros.compiled import scoring as compiled_scoring
from relpose_ros.geometry.essential import essential
from relpose_ros.geometry.residuals import algebraic, sampson_angular
from relpose_ros.problem import Problem
from relpose_ros.result import RelPoseResult

PREVIEW = 50  # pairs used to pick the best of the up-to-10 five-point roots before full scoring
BATCH = 64  # samples solved per numpy call after the first min_iterations


def draw_samples(rng, n: int, b: int, size: int) -> np.ndarray:
    """(b, size) index rows, each without repetition."""
    if n <= 64:
        return np.argpartition(rng.random((b, n)), size - 1, axis=1)[:, :size]
    idx = rng.integers(0, n, (b, size))
    while True:
        s = np.sort(idx, axis=1)
        dup = (s[:, 1:] == s[:, :-1]).any(axis=1)
        if not dup.any():
            return idx
        idx[dup] = rng.integers(0, n, (int(dup.sum()), size))


def msac(e: np.ndarray, th: float) -> np.ndarray:
    return np.minimum(e * e, th * th).sum(axis=-1)


def msac_scores(f1: np.ndarray, f2: np.ndarray, Es: np.ndarray, th: float) -> np.ndarray:
    """(k,) MSAC scores sum_i min(e_i^2, th^2) of k hypotheses Es (k, 3, 3) on unit bearings,
    e the angular Sampson error (geometry.residuals.sampson_angular); compiled, one pass."""
    return compiled_scoring.msac_scores(np.ascontiguousarray(f1, dtype=float),
                                        np.ascontiguousarray(f2, dtype=float),
                                        np.ascontiguousarray(Es, dtype=float), float(th) * float(th))


def iterations_needed(w: float, sample: int, conf: float) -> float:
    if w >= 1.0:
        return 0.0
    p = w**sample
    return np.inf if p <= 0 else np.log(1 - conf) / np.log(max(1e-300, 1 - p))


def finish(res: RelPoseResult, mask: np.ndarray, t0: float, info: dict) -> RelPoseResult:
    """Express a consensus-set result over the input pairs (certificate refers to mask)."""
    full_info = dict(res.info)
    full_info.update(info, num_inliers=int(mask.sum()))
    return dataclasses.replace(res, inliers=mask.copy(), num_pairs=mask.size,
                               solve_time_s=time.perf_counter() - t0, info=full_info)


def solve_subset(solve, problem: Problem, mask: np.ndarray, weights) -> RelPoseResult:
    w = None if weights is None else problem.weights[mask]
    return solve(problem.f1[mask], problem.f2[mask], weights=w)


def msac_score(problem: Problem, res: RelPoseResult, th: float) -> float:
    return float(msac(residuals(problem, res)[0], th)) if res.R is not None else np.inf


def residuals(problem: Problem, res: RelPoseResult) -> tuple[np.ndarray, np.ndarray]:
    """(angular Sampson errors e_i, Sampson denominators d_i with r_alg,i^2 = e_i^2 d_i)."""
    if res.R is None:
        return np.full(problem.num_pairs, np.inf), np.ones(problem.num_pairs)
    e = sampson_angular(problem.f1, problem.f2, essential(res.R, res.t))
    r = np.abs(algebraic(problem.f1, problem.f2, res.R, res.t))
    return e, np.clip((r / np.maximum(e, 1e-300)) ** 2, 1e-3, None)
