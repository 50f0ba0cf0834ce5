"""Robust estimation on top of the certified solver (ROS-free): LO-MSAC and GNC-TLS.

    res = solve_relative_pose(f1, f2, method="auto", robust="ransac")   # or robust="gnc"
    res.inliers                      # bool mask over the input pairs
    verify_certificate(f1, f2, res)  # the certificate refers to the pairs res.inliers selects

Residual: the angular Sampson error e_i (rad) of degeneracy.sampson_angular (first-order distance of
both bearings to the epipolar constraint; e ~ N(0, sigma^2) for tangent-plane noise sigma per axis).
Default threshold 2.5e-3 rad (~2 px at f = 800 px, ~4 sigma at sigma = 0.5 px).

ransac: 5-point hypotheses from five_point.five_point_batch (Stewenius' action-matrix form of Nister's solver in
plain numpy on the bearings themselves, batched: the first min_iterations samples in one call, then
up to BATCH per call; five_point, OpenCV's solver on one sample, is kept as a reference), MSAC
scoring sum min(e^2, th^2) of all roots of a batch at once (the best of each sample's roots picked
on a random 50-pair preview when N > 200), local optimization (linear non-minimal refit on the
consensus set, iterated) on a batch's best when it beats the best so far, adaptive stopping
k = log(1 - p) / log(1 - w^5) checked per batch, seeded RNG. A rotation-only model (2-point Kabsch,
batched likewise, angular threshold 1.7 th on |f1 - R f2|, equal acceptance rate for 2 vs 1 dof)
competes: it wins when it explains >= 95% of the epipolar consensus, because under pure rotation every
E = [t]x R fits and an epipolar consensus also admits outliers near arbitrary epipolar planes.
Finally the user's method solves the consensus set (certified or not, exactly as without robust);
its solution re-selects the inliers and the set is re-solved while the MSAC score improves (at most
`reconsensus` = 2 more solves): res.inliers is the set of the returned solve.

gnc: relpose_ros/gnc.py.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from relpose_ros.degeneracy.classify import essential, kabsch, rotation_residual_sq, sampson_angular
from relpose_ros.robust.five_point import five_point_batch
from relpose_ros.problem import Problem
from relpose_ros.result import RelPoseResult

MODES = ("ransac", "gnc")
PREVIEW = 50  # pairs used to pick the best of the up-to-10 five-point roots before full scoring


@dataclass(frozen=True)
class RobustOptions:
    threshold: float = 2.5e-3  # rad, angular Sampson error (inlier if e <= threshold)
    confidence: float = 0.999
    max_iterations: int = 2000
    min_iterations: int = 20
    seed: int = 0
    rotation_ratio: float = 0.95  # rotation-only consensus wins if >= this fraction of the epipolar one
    rotation_threshold_factor: float = 1.7
    lo_iterations: int = 3
    reconsensus: int = 2  # extra solves re-selecting inliers with the solver's own solution
    gnc_factor: float = 1.4
    gnc_max_iterations: int = 60


# ------------------------------------------------------------------------------------ residuals, samples
def sampson_many(f1: np.ndarray, f2: np.ndarray, Es: np.ndarray) -> np.ndarray:
    """(k, N) angular Sampson errors of k hypotheses (degeneracy.sampson_angular each; the
    reference that _sampson_sq_unit, the fast form on the sampling path, is tested against)."""
    return np.stack([sampson_angular(f1, f2, E) for E in Es]).reshape(len(Es), len(f1))


def _sampson_sq_unit(f1T: np.ndarray, f2T: np.ndarray, Es: np.ndarray) -> np.ndarray:
    """(k, N) squared angular Sampson errors for unit bearings given transposed (3, N):
    |P1 E f2|^2 = |E f2|^2 - r^2 when |f1| = 1 (same for the other side), no sqrt."""
    Ef2 = Es @ f2T
    Etf1 = Es.transpose(0, 2, 1) @ f1T
    r = np.einsum("in,kin->kn", f1T, Ef2)
    r2 = r * r
    den = np.einsum("kin,kin->kn", Ef2, Ef2) + np.einsum("kin,kin->kn", Etf1, Etf1) - 2 * r2
    return r2 / np.maximum(den, 1e-300)


def _draw_samples(rng, n: int, b: int, size: int) -> np.ndarray:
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


# ------------------------------------------------------------------------------------ LO-MSAC
def _msac(e: np.ndarray, th: float) -> np.ndarray:
    return np.minimum(e * e, th * th).sum(axis=-1)


def _iterations_needed(w: float, sample: int, conf: float) -> float:
    if w >= 1.0:
        return 0.0
    p = w**sample
    return np.inf if p <= 0 else np.log(1 - conf) / np.log(max(1e-300, 1 - p))


def essential_linear_unit(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Least-squares E (f1^T E f2 = 0, unit bearings, |E|_F fixed) projected to singular values
    (1, 1, 0): the non-minimal linear fit used in the LO step."""
    A = np.einsum("ni,nj->nij", f1, f2).reshape(-1, 9)
    E = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3)
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def _local_opt(problem: Problem, E: np.ndarray, th: float, iters: int):
    """LO step: linear non-minimal refit on the consensus set, re-score, repeat while the MSAC
    score drops (the final model comes from the user's solver on the consensus set anyway)."""
    e = sampson_angular(problem.f1, problem.f2, E)
    score = _msac(e, th)
    for _ in range(iters):
        mask = e <= th
        if mask.sum() < 8:
            break
        E2 = essential_linear_unit(problem.f1[mask], problem.f2[mask])
        e2 = sampson_angular(problem.f1, problem.f2, E2)
        s2 = _msac(e2, th)
        if s2 >= score:
            break
        E, e, score = E2, e2, s2
    return E, e, score


BATCH = 64  # 5-point samples solved per numpy call after the first min_iterations


def ransac_essential(problem: Problem, opt: RobustOptions, rng) -> tuple[np.ndarray, np.ndarray, int]:
    """(E, errors, iterations) of the best LO-MSAC hypothesis.

    Samples are drawn and solved in batches (the first is min_iterations samples, then up
    to BATCH, never beyond the adaptive count): all roots of a batch are scored at once and LO runs
    on the batch's best root when it beats the best so far. A batch completes even when the
    stopping count is reached inside it, so at least as many samples are tried as sequentially."""
    n, th = problem.num_pairs, opt.threshold
    th2 = th * th
    f1T, f2T = problem.f1.T, problem.f2.T
    best = (np.inf, None, None)
    k, it = float(opt.max_iterations), 0
    while it < min(k, opt.max_iterations):
        left = int(np.ceil(min(k, opt.max_iterations))) - it
        b = max(1, min(left, opt.min_iterations if it == 0 else BATCH))
        it += b
        idx = _draw_samples(rng, n, b, 5)
        Es, valid = five_point_batch(problem.f1[idx], problem.f2[idx])
        if not valid.any():
            continue
        if n > 4 * PREVIEW:  # preemptive: rank each sample's roots on one random preview
            pv = rng.choice(n, PREVIEW, replace=False)
            sp = np.minimum(_sampson_sq_unit(f1T[:, pv], f2T[:, pv], Es.reshape(-1, 3, 3)), th2)
            sp = np.where(valid, sp.sum(axis=1).reshape(b, 10), np.inf)
            keep = np.isfinite(sp.min(axis=1))
            H = Es[np.arange(b), np.argmin(sp, axis=1)][keep]
        else:
            H = Es[valid]
        scores = np.minimum(_sampson_sq_unit(f1T, f2T, H), th2).sum(axis=1)
        j = int(np.argmin(scores))
        if scores[j] < best[0]:
            E, e, sc = _local_opt(problem, H[j], th, opt.lo_iterations)
            best = (sc, E, e)
            w = float(np.mean(e <= th))
            k = max(opt.min_iterations, _iterations_needed(w, 5, opt.confidence))
    return best[1], best[2], it


def _kabsch_batch(H: np.ndarray) -> np.ndarray:
    """Closest rotations (B, 3, 3) to the correlation matrices H = sum f1 f2^T (B, 3, 3)."""
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U * np.stack([np.ones_like(d), np.ones_like(d), np.where(d == 0, 1.0, d)], axis=-1)[:, None, :]
    return U @ Vt


def ransac_rotation(problem: Problem, opt: RobustOptions, rng, iterations: int) -> np.ndarray:
    """Inlier mask of the best 2-point rotation-only MSAC (threshold factor * th on |f1 - R f2|).
    Batched like ransac_essential; |f1 - R f2|^2 = 2 - 2 f1^T R f2 for unit bearings."""
    n = problem.num_pairs
    th = opt.threshold * opt.rotation_threshold_factor
    th2 = th * th
    F12 = (problem.f1[:, :, None] * problem.f2[:, None, :]).reshape(n, 9)  # f1_i f2_j
    best, best_mask = np.inf, np.zeros(n, bool)
    k, it = float(iterations), 0
    while it < min(k, iterations):
        left = int(np.ceil(min(k, iterations))) - it
        b = max(1, min(left, opt.min_iterations if it == 0 else BATCH))
        it += b
        idx = _draw_samples(rng, n, b, 2)
        Rs = _kabsch_batch(F12[idx].sum(axis=1).reshape(b, 3, 3))
        d2 = np.maximum(2.0 - 2.0 * Rs.reshape(b, 9) @ F12.T, 0.0)  # (b, n)
        sc = np.minimum(d2, th2).sum(axis=1)
        j = int(np.argmin(sc))
        if sc[j] < best:
            mask = d2[j] <= th2
            R = kabsch(problem.f1[mask], problem.f2[mask], problem.weights[mask])  # LO: refit
            d2r = rotation_residual_sq(problem.f1, problem.f2, R)
            best, best_mask = min(sc[j], np.minimum(d2r, th2).sum()), d2r <= th2
            k = max(opt.min_iterations, _iterations_needed(float(best_mask.mean()), 2, opt.confidence))
    return best_mask


# ------------------------------------------------------------------------------------ drivers
def _finish(res: RelPoseResult, mask: np.ndarray, t0: float, info: dict) -> RelPoseResult:
    """Express a consensus-set result over the input pairs (certificate refers to mask)."""
    full_info = dict(res.info)
    full_info.update(info, num_inliers=int(mask.sum()))
    return dataclasses.replace(res, inliers=mask.copy(), num_pairs=mask.size,
                               solve_time_s=time.perf_counter() - t0, info=full_info)


def _solve_subset(solve, problem: Problem, mask: np.ndarray, weights) -> RelPoseResult:
    w = None if weights is None else problem.weights[mask]
    return solve(problem.f1[mask], problem.f2[mask], weights=w)


def run_ransac(problem: Problem, solve, weights=None, opt: RobustOptions = RobustOptions()):
    """LO-MSAC + rotation-only competitor + the user's solver on the consensus set."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(opt.seed)
    n = problem.num_pairs
    if n < 5:
        return _finish(solve(problem.f1, problem.f2, weights=weights), np.ones(n, bool), t0,
                       {"robust": "ransac", "robust_note": "fewer than 5 pairs: no sampling"})
    E, e, iters = ransac_essential(problem, opt, rng)
    mask_e = np.zeros(n, bool) if e is None else e <= opt.threshold
    info = {"robust": "ransac", "ransac_iterations": iters, "threshold_rad": opt.threshold,
            "epipolar_consensus": int(mask_e.sum())}
    alt = rotation_alternative(problem, solve, weights, mask_e, opt, rng, info)
    if alt is not None:
        return _finish(alt[0], alt[1], t0, info)
    res, mask, rounds = _reconsensus(problem, solve, weights, mask_e, opt)
    return _finish(res, mask, t0, dict(info, consensus_model="essential", reconsensus_rounds=rounds))


def rotation_alternative(problem: Problem, solve, weights, mask_e: np.ndarray, opt: RobustOptions,
                         rng, info: dict):
    """(result, mask) of the rotation-only consensus when it reaches rotation_ratio of the epipolar
    one and its solve is classified pure_rotation, else None. Only then can the parallax test run on
    a set free of the outliers an arbitrary E = [t]x R admits. Updates info."""
    # enough 2-point samples to find a model of that size with the requested confidence
    w_needed = opt.rotation_ratio * float(mask_e.mean())
    k_rot = min(opt.max_iterations, _iterations_needed(w_needed, 2, opt.confidence) if w_needed > 0 else 1)
    mask_r = ransac_rotation(problem, opt, rng, int(max(opt.min_iterations, np.ceil(k_rot))))
    info.update(rotation_consensus=int(mask_r.sum()), consensus_model="essential")
    if not (mask_r.sum() >= opt.rotation_ratio * mask_e.sum() and mask_r.sum() > 0):
        return None
    res = _solve_subset(solve, problem, mask_r, weights)
    if res.status == "pure_rotation" or mask_e.sum() == 0:
        info["consensus_model"] = "rotation"
        return res, mask_r
    return None


def _reconsensus(problem: Problem, solve, weights, mask: np.ndarray, opt: RobustOptions):
    """Solve the consensus set; re-select inliers with that solution and re-solve while the MSAC
    score improves (at most opt.reconsensus solves more). Returns (result, its mask, rounds)."""
    res = _solve_subset(solve, problem, mask, weights)
    score = _score(problem, res, opt.threshold)
    for k in range(opt.reconsensus):
        e = _residuals(problem, res)[0]
        new = e <= opt.threshold
        if np.array_equal(new, mask) or new.sum() < 5:
            return res, mask, k
        res2 = _solve_subset(solve, problem, new, weights)
        s2 = _score(problem, res2, opt.threshold)
        if not s2 < score:
            return res, mask, k
        res, mask, score = res2, new, s2
    return res, mask, opt.reconsensus


def _score(problem: Problem, res: RelPoseResult, th: float) -> float:
    return float(_msac(_residuals(problem, res)[0], th)) if res.R is not None else np.inf


def _residuals(problem: Problem, res: RelPoseResult) -> tuple[np.ndarray, np.ndarray]:
    """(angular Sampson errors e_i, Sampson denominators d_i with r_alg,i^2 = e_i^2 d_i)."""
    if res.R is None:
        return np.full(problem.num_pairs, np.inf), np.ones(problem.num_pairs)
    e = sampson_angular(problem.f1, problem.f2, essential(res.R, res.t))
    r = np.abs(np.cross(problem.f1, problem.f2 @ res.R.T) @ res.t)
    return e, np.clip((r / np.maximum(e, 1e-300)) ** 2, 1e-3, None)


def run(problem: Problem, mode: str, solve, weights=None, options: RobustOptions | None = None):
    """Dispatch for solve_relative_pose(robust=mode); solve(f1, f2, weights=...) -> RelPoseResult."""
    opt = options or RobustOptions()
    if mode == "ransac":
        return run_ransac(problem, solve, weights, opt)
    if mode == "gnc":
        from relpose_ros.robust.gnc import run_gnc

        return run_gnc(problem, solve, weights, opt)
    raise ValueError(f"unknown robust mode {mode!r}; expected None or one of {MODES}")


def solve_robust(f1, f2, mode: str = "ransac", method: str = "auto", weights=None,
                 options: RobustOptions | None = None, **kw) -> RelPoseResult:
    """Like solve_relative_pose(..., robust=mode) with explicit RobustOptions (threshold, seed...)."""
    from functools import partial

    from relpose_ros.core import solve_relative_pose
    from relpose_ros.problem import validate_bearings

    problem = validate_bearings(f1, f2, weights)
    solve = partial(solve_relative_pose, method=method, robust=None, **kw)
    return run(problem, mode, solve, weights, options)
