"""Public entry point: solve_relative_pose() and verify_certificate(). No ROS imports.

    res = solve_relative_pose(f1, f2, method="auto", focal_px=500.0)
    res.R, res.t            # camera 2 in camera 1: X1 = R X2 + s t, s > 0, |t| = 1 (refined)
    res.R_certified, res.t_certified  # the certified optimum of the algebraic cost
    res.certified, res.gap  # certified only from a recomputable lower bound (algebraic problem)
    verify_certificate(f1, f2, res)  # == res.lower_bound up to rounding

Pipeline per call: validate (problem.py) -> [robust consensus (robust/), which calls back into the
solve below on the consensus set] -> solve (certificate/essential16 fast path, extra local starts,
certificate/shor40 SDP; or the seed's baselines) -> result with the certificate's verdict ->
degeneracy relabelling (degeneracy/) -> geometric refinement (local/refinement.py) -> support test
of the final inliers (robust/support.py, ransac only).
"""
from __future__ import annotations

import dataclasses
import time
from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from relpose_ros.certificate.bound import DEFAULT_ABS_TOL, DEFAULT_REL_TOL, check_tolerances, is_certified
from relpose_ros.certificate.essential16.pipeline import solve_fast, solve_fast_fused
from relpose_ros.certificate.outcome import Certified
from relpose_ros.certificate.shor40.lifting import data_matrix
from relpose_ros.certificate.shor40.pipeline import solve_seed_sdp
from relpose_ros.degeneracy.basins import basin_minima, basin_starts, pose_minimum, second_basin
from relpose_ros.degeneracy.classify import relabelled
from relpose_ros.geometry.cheirality import cheirality_counts
from relpose_ros.geometry.essential import decompose_essential, reflect_about, separation_deg, symmetric_candidates
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.local.covariance import direction_sigma_deg, profile_widened, sampson_covariances
from relpose_ros.local.eigensolver import eigensolver
from relpose_ros.local.linear import eight_point
from relpose_ros.local.refinement import DEFAULT_LOSS, refine_certified
from relpose_ros.local.sampson import residuals
from relpose_ros.problem import MIN_PAIRS, Problem, epipolar_cost, validate_bearings
from relpose_ros.result import RelPoseResult
from relpose_ros.robust import dispatch as robust_dispatch
from relpose_ros.robust.options import RobustOptions
from relpose_ros.robust.support import check_support, support_thresholds

METHODS = ("sdp", "fast", "auto", "8pt", "8pt+eig")
ROBUST_MODES = (None, "ransac", "gnc")
REFINEMENTS = ("sampson", None)
_DEFAULT_OPTIONS = RobustOptions()
_REFINE_OPTIONS = dataclasses.replace(_DEFAULT_OPTIONS, reconsensus=0)  # both built once, not per call
UNREFINED = ("pure_rotation", "no_consensus", "insufficient_data", "invalid_input", "solver_failure",
             "solver_timeout")  # statuses whose pose is not refined (pure rotation: t unobservable)


def solve_relative_pose(f1, f2, method: str = "auto", weights=None, robust=None, *,
                        abs_tol: float = DEFAULT_ABS_TOL, rel_tol: float = DEFAULT_REL_TOL,
                        min_pairs: int = MIN_PAIRS,
                        robust_options: RobustOptions | None = None, refine: str | None = "sampson",
                        focal_px: float | None = None, threshold_px: float = 1.0) -> RelPoseResult:
    """Relative pose from N bearing pairs f1[i] (camera 1) <-> f2[i] (camera 2), each (N, 3).

    method: "sdp" (the seed's certified relaxation), "fast" (local solve + dual certificate of
    the 16-variable essential form), "auto" (default: fast, then extra local starts, then sdp;
    res.method names the path that produced the result), "8pt", "8pt+eig" (the seed's baselines).
    weights: optional per-pair non-negative weights of the squared epipolar residuals.
    robust: None, "ransac" or "gnc" (robust_options: thresholds, seed, ...); the certificate then
    refers to the consensus set res.inliers_certified, res.inliers are the refined pose's inliers.
    refine: "sampson" (default): the published (R, t) is the robust Sampson refinement of the
    certified optimum (local/refinement.py; kept in res.R_certified, res.t_certified); None: the
    published pose is that optimum. focal_px (pixels per unit of normalized coordinate) and
    threshold_px: the inlier threshold and the refinement's loss scale are threshold_px / focal_px
    radians of angular Sampson error; without focal_px, robust_options.threshold (default 2.5e-3
    rad, about 1 px at f = 400 px). With focal_px it overrides robust_options.threshold.
    abs_tol is per unit weight: the absolute gap allowed is abs_tol x the smallest positive weight
    (the seed's 1e-9 for unit weights), so rescaling all weights rescales cost, bound and tolerance
    alike, and a few heavy weights cannot loosen it. abs_tol <= 1e-6, rel_tol <= 1e-3.
    Raises ValueError on malformed input (shapes, NaN/inf, zero vectors, bad weights/arguments).
    Returns status "insufficient_data" below min_pairs (default 8) pairs.
    """
    t0 = time.perf_counter()
    _check_arguments(method, robust, abs_tol, rel_tol, min_pairs)
    opt = _options(robust_options, refine, focal_px, threshold_px)
    if robust is None and method in ("fast", "auto"):  # validation and first start in one kernel
        problem, res = _solve_fused(f1, f2, method, weights, abs_tol, rel_tol, min_pairs, t0)
        if refine is None:
            return res
    elif robust is None:
        problem = validate_bearings(f1, f2, weights)
        res = _solve(problem, method, weights, abs_tol, rel_tol, min_pairs, t0)
    else:
        problem = validate_bearings(f1, f2, weights)
        inner = partial(solve_relative_pose, method=method, abs_tol=abs_tol, rel_tol=rel_tol,
                        min_pairs=min_pairs, refine=None)
        res = robust_dispatch.run(problem, robust, inner, weights, opt)
    if refine is not None:
        res = _refine(problem, res, opt.threshold, weights is not None, robust is not None)
    if robust == "ransac":
        res = _support(problem, res, opt)
    return dataclasses.replace(res, solve_time_s=time.perf_counter() - t0)


def _solve(problem: Problem, method: str, weights, abs_tol, rel_tol, min_pairs, t0) -> RelPoseResult:
    """The certified (or baseline) solve of all pairs of the problem."""
    user_weights = weights is not None
    n_eff = problem.num_effective
    need = _needed(method, min_pairs)
    if n_eff < need:
        return _too_few(problem, method, need, t0)
    tol = (abs_tol * problem.weight_unit, rel_tol)  # abs_tol in the cost's units
    if method in ("fast", "auto"):
        return _solve_fast_or_fallback(problem, method, t0, tol, user_weights)
    R8, t8 = eight_point(problem)
    if method == "8pt":
        return _result(problem, R8, t8, None, method, t0, tol)
    C = data_matrix(problem)
    if method == "8pt+eig":
        return _result(problem, *eigensolver(C, R8), None, method, t0, tol)
    try:
        out = solve_seed_sdp(C, problem.essential_data, extra_starts=symmetric_candidates(R8, t8),
                             weights=_certificate_weights(problem, user_weights), abs_tol=tol[0],
                             rel_tol=tol[1])
    except Exception as exc:  # Clarabel numerical failure: report, never certify
        res = _result(problem, R8, t8, None, method, t0, tol)
        return dataclasses.replace(res, status="solver_failure", info={"error": repr(exc)})
    return _result(problem, out.R, out.t, out, "sdp", t0, tol)


def _solve_fused(f1, f2, method: str, weights, abs_tol, rel_tol, min_pairs, t0) -> tuple[Problem, RelPoseResult]:
    """fast / auto without robust mode: validation, the first start, the cheirality vote and the
    degeneracy statistics in one compiled call (solve_fast_fused); the result when that start
    certifies, else the Python path from the validated problem (more starts, the SDP for auto)."""
    user_weights = weights is not None
    need = _needed(method, min_pairs)
    fs = solve_fast_fused(f1, f2, weights, need, abs_tol, rel_tol)
    problem = fs.problem
    if fs.too_few:
        return problem, _too_few(problem, method, need, t0)
    tol = (abs_tol * problem.weight_unit, rel_tol)
    first = None
    if fs.out is not None:
        R, t = fs.candidates[fs.choice]
        first = fs.out, _assemble(problem, fs.candidates, R, t, fs.n_front, fs.cost, fs.out, "fast", t0, tol,
                                  (fs.parallax, fs.homography))
    return problem, _solve_fast_or_fallback(problem, method, t0, tol, user_weights, first)


def _needed(method: str, min_pairs: int) -> int:
    return max(min_pairs, MIN_PAIRS if method.startswith("8pt") else 5)


def _too_few(problem: Problem, method: str, need: int, t0: float) -> RelPoseResult:
    return _empty(problem, method, "insufficient_data", t0,
                  f"{problem.num_effective} pairs with positive weight < minimum {need}")


def verify_certificate(f1, f2, res: RelPoseResult) -> float:
    """Recompute the lower bound from the data and res.certificate alone (the pairs
    res.inliers_certified, else res.inliers, selects): equal to res.lower_bound up to rounding."""
    if res.certificate is None:
        raise ValueError("result carries no certificate")
    f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
    mask = res.inliers if res.inliers_certified is None else res.inliers_certified
    if mask is not None:
        f1, f2 = f1[mask], f2[mask]
    return res.certificate.verify(validate_bearings(f1, f2, res.certificate.weights))


# ------------------------------------------------------------------------------------------ stages
def _options(robust_options, refine, focal_px, threshold_px) -> RobustOptions:
    """Robust options with the pixel threshold applied; one certified solve of the consensus set
    when refining (the refinement re-selects the inliers instead of the re-consensus solves)."""
    if refine not in REFINEMENTS:
        raise ValueError(f"unknown refine {refine!r}; expected 'sampson' or None")
    opt = robust_options or _DEFAULT_OPTIONS
    if focal_px is not None:
        for name, v in (("focal_px", focal_px), ("threshold_px", threshold_px)):
            if isinstance(v, bool) or not np.isfinite(float(v)) or float(v) <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        opt = dataclasses.replace(opt, threshold=float(threshold_px) / float(focal_px))
    if refine is not None and opt.reconsensus != 0:
        opt = _REFINE_OPTIONS if opt is _DEFAULT_OPTIONS else dataclasses.replace(opt, reconsensus=0)
    return opt


def _refine(problem: Problem, res: RelPoseResult, scale: float, user_weights: bool,
            robust: bool) -> RelPoseResult:
    """The published pose: the robust Sampson refinement of the certified optimum (local/refinement.py),
    on the pairs it supports with a consensus (Huber at the inlier scale, the consensus' best model as
    an extra start; the final inliers from the refined pose), on all pairs without (least squares).
    Pure rotations and failed solves are not refined."""
    if res.R is None or res.status in UNREFINED:
        return res
    w = problem.weights if user_weights else None
    starts = []
    if robust:
        starts = [decompose_essential(res.info["consensus_E"])[0]] if res.info.get("consensus_E") is not None else []
        ref = refine_certified(problem.f1, problem.f2, res.R, res.t, scale, w, starts, DEFAULT_LOSS)
    else:
        ref = refine_certified(problem.f1, problem.f2, res.R, res.t, scale, w, kind="squared",
                               rounds=0, support_factor=None)
    if ref is None:
        return res
    kind = DEFAULT_LOSS if robust else "squared"
    cov, floored = _covariances(problem, ref, w, robust)
    minima = [] if res.status == "ambiguous" else _basin_minima(problem, res.R, ref, w, kind, starts)
    alt = _second_basin(problem, ref, cov, w, minima)
    drop = None
    if alt is not None and alt["delta_sigma2"] < 0.0 and alt["behind"][0] <= alt["behind"][1]:
        # publish the lower minimum unless it is less physical; test the rest against it
        f1, f2, _ = _on_support(problem, ref, w)
        minima = [m for m in minima if m[0] is not alt["R"]] + [pose_minimum(f1, f2, ref.R, ref.t, ref.geometric_cost)]
        ref, drop = _moved(problem, res, ref, alt, scale), -alt["delta_sigma2"]
        cov, floored = _covariances(problem, ref, w, robust)
        alt = _second_basin(problem, ref, cov, w, minima)
    sel = ref.support
    cov, widening = _widened(problem, ref, w, robust, floored)
    out = dict(R=ref.R, t=ref.t, candidates=tuple(symmetric_candidates(ref.R, ref.t)),
               geometric_cost=ref.geometric_cost, refined=True, refinement_angle_deg=ref.rotation_change_deg,
               direction_sigma_deg=direction_sigma_deg(cov, ref.t), covariance=cov,
               info=dict(res.info, refinement_start=ref.start, refinement_iterations=ref.iterations,
                         refinement_translation_change_deg=ref.translation_change_deg,
                         refinement_support=int(sel.sum()), covariance_widening=widening.tolist()))
    if drop is not None:
        out["info"]["refinement_basin_drop_sigma2"] = drop
    if res.status == "ambiguous":  # the refinement may have moved into an alternative's basin
        out["alternatives"] = _other_poses(ref.R, ref.t, [(res.R, res.t), *res.alternatives])
    elif alt is not None:
        out.update(status="ambiguous", certified=False, alternatives=((alt.pop("R"), alt.pop("t")),))
        out["info"].update(degeneracy="a second minimum of the geometric cost within noise, outside the "
                           "local covariance", second_basin=alt)
    if robust:
        out.update(inliers=ref.inliers, inliers_certified=res.inliers)
        out["info"].update(num_inliers=int(ref.inliers.sum()), num_inliers_certified=int(res.inliers.sum()))
    return dataclasses.replace(res, **out)


def _moved(problem: Problem, res: RelPoseResult, ref, alt: dict, threshold: float):
    """The refinement moved to the lower minimum `alt` (basins.second_basin's figures)."""
    e = residuals(problem.f1, problem.f2, alt["R"], alt["t"])
    return dataclasses.replace(ref, R=alt["R"], t=alt["t"], geometric_cost=alt["cost"], inliers=np.abs(e) <= threshold,
                               rotation_change_deg=rotation_angle_deg(res.R, alt["R"]),
                               translation_change_deg=direction_angle_deg(res.t, alt["t"]))


def _on_support(problem: Problem, ref, w) -> tuple:
    """(f1, f2, weights) of the pairs the refinement used."""
    sel = ref.support
    return problem.f1[sel], problem.f2[sel], None if w is None else w[sel]


def _covariances(problem: Problem, ref, w, robust: bool) -> tuple[np.ndarray, np.ndarray]:
    """The local covariances (local/covariance.py) of the refined pose on its support: the second-basin
    test's, and the floored one that _widened widens into the published one."""
    f1, f2, ws = _on_support(problem, ref, w)
    return sampson_covariances(f1, f2, ref.R, ref.t, ws, ref.scale if robust else None,
                               DEFAULT_LOSS if robust else "squared")


def _widened(problem: Problem, ref, w, robust: bool, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The published covariance: the local one (_covariances' floored one) with the direction
    widened to the cost's profile (local/covariance.py profile_widened), and the factors."""
    f1, f2, ws = _on_support(problem, ref, w)
    return profile_widened(f1, f2, ref.R, ref.t, cov, ws, ref.scale if robust else None,
                           DEFAULT_LOSS if robust else "squared")


def _basin_minima(problem: Problem, R_certified, ref, w, kind: str, extra) -> list:
    """degeneracy/basins.py's other minima of the refinement's cost on its support."""
    f1, f2, ws = _on_support(problem, ref, w)
    return basin_minima(f1, f2, basin_starts(f1, f2, R_certified, ref.R, ref.t, ws, extra), ref.scale, ws, kind)


def _second_basin(problem: Problem, ref, cov, w, minima) -> dict | None:
    """degeneracy/basins.py's competing minimum of the published pose on the refinement's support, or None."""
    if not minima:  # the usual case: the gate found one basin
        return None
    f1, f2, ws = _on_support(problem, ref, w)
    return second_basin(f1, f2, ref.R, ref.t, cov, ref.geometric_cost, minima, ws)


def _other_poses(R, t, poses, min_deg: float = 1.0) -> tuple:
    """The poses at least min_deg in rotation from every symmetric copy of (R, t)."""
    return tuple((Ra, ta) for Ra, ta in poses if separation_deg(R, t, Ra) >= min_deg)


def _support(problem: Problem, res: RelPoseResult, opt: RobustOptions) -> RelPoseResult:
    """The a-contrario support test (robust/support.py) of the final inliers of a refined pose."""
    if not res.refined or res.status == "no_consensus":
        return res
    rng = np.random.default_rng(opt.seed + 1)
    ths = support_thresholds(opt.threshold, res.info.get("consensus_window_rad", opt.threshold),
                             opt.rotation_threshold_factor)
    return check_support(problem, res, res.info.get("support_tests", 1), ths, rng)


def _check_arguments(method, robust, abs_tol, rel_tol, min_pairs) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    if robust not in ROBUST_MODES:
        raise ValueError(f"unknown robust mode {robust!r}; expected None, 'ransac' or 'gnc'")
    check_tolerances(abs_tol, rel_tol)
    if isinstance(min_pairs, bool) or not isinstance(min_pairs, (int, np.integer)) or min_pairs < 1:
        raise ValueError(f"min_pairs must be a positive integer, got {min_pairs!r}")


def _solve_fast_or_fallback(problem: Problem, method: str, t0: float, tol, user_weights: bool, first=None):
    """fast: one local solve + certificate. auto: that, then extra starts (8pt, its reflection,
    random rotations), then the seed's SDP; res.method says which path produced the result.
    first: (solve_fast's outcome, its result) when already computed."""
    CE = problem.essential_data
    w = _certificate_weights(problem, user_weights)
    if first is None:
        out = solve_fast(CE, abs_tol=tol[0], rel_tol=tol[1], weights=w)
        res = _result(problem, out.R, out.t, out, "fast", t0, tol)
    else:
        out, res = first
    if method == "fast":
        return res
    tight = (min(tol[0], DEFAULT_ABS_TOL * problem.weight_unit), min(tol[1], DEFAULT_REL_TOL))
    if _settled(problem, res, tight):
        return res
    out2 = solve_fast(CE, starts=_extra_starts(problem, out.R, out.t), abs_tol=tol[0], rel_tol=tol[1],
                      weights=w)
    res2 = _result(problem, out2.R, out2.t, out2, "fast+starts", t0, tol)
    if _settled(problem, res2, tight):
        return res2
    try:
        sdp = solve_seed_sdp(data_matrix(problem), CE, extra_starts=[(out2.R, out2.t), (out.R, out.t)],
                             weights=w, abs_tol=tol[0], rel_tol=tol[1])
    except Exception as exc:  # keep the best local answer, uncertified
        return dataclasses.replace(res2, info=dict(res2.info, sdp_error=repr(exc)))
    return _result(problem, sdp.R, sdp.t, sdp, "sdp", t0, tol)


def _settled(problem: Problem, res: RelPoseResult, tight) -> bool:
    """Certified, or degenerate at an optimum certified at the default tolerances or tighter (a
    degenerate label on an uncertified local minimum is not final: a better minimum may be found;
    a loose user tolerance must not stop the search there either). The optimum's own cost decides,
    not the reported pose's: a pure rotation reports the Kabsch rotation, whose cost is higher."""
    if res.certified or not res.optimum_certified:
        return res.certified
    return is_certified(epipolar_cost(problem, res.R_certified, res.t_certified), res.lower_bound, *tight)


def _extra_starts(problem: Problem, R, t, n_random: int = 4):
    """Local starts for a second try: 8pt, the reflected rotation, seeded random rotations."""
    rots = Rotation.random(n_random, random_state=12345).as_matrix()
    return [eight_point(problem), (reflect_about(t) @ R, t)] + [(Rr @ R, t) for Rr in rots]


def _certificate_weights(problem: Problem, user_weights: bool):
    return problem.weights.copy() if user_weights else None


def _disambiguate(problem: Problem, R, t):
    """The 4 symmetric candidates and the one with most points in front of both cameras."""
    cands = symmetric_candidates(R, t)  # (R, t), (R, -t), (P_t R, t), (P_t R, -t)
    counts = [*cheirality_counts(problem.f1, problem.f2, R, t),
              *cheirality_counts(problem.f1, problem.f2, cands[2][0], t)]
    return tuple(cands), cands[int(np.argmax(counts))], max(counts)


def _result(problem: Problem, R, t, out: Certified | None, method: str, t0: float, tol) -> RelPoseResult:
    """The result of one solve: cheirality choice, cost from the bearings, then _assemble."""
    cands, (R, t), n_front = _disambiguate(problem, R, t)
    f = epipolar_cost(problem, R, t)  # from the bearings: no cancellation in a quadratic form
    return _assemble(problem, cands, R, t, n_front, f, out, method, t0, tol)


def _assemble(problem: Problem, cands, R, t, n_front: int, f: float, out: Certified | None, method: str,
              t0: float, tol, stats=None) -> RelPoseResult:
    """The result at the cheirality-chosen (R, t) with cost f: the certificate's verdict (gap
    within tol), then the degeneracy relabelling (stats: relabelled()'s, if already computed)."""
    n = problem.num_pairs
    info = {"cheirality_inliers": n_front}
    fields = dict(R=R, t=t, cost=f, method=method, candidates=cands, num_pairs=n, inliers=np.ones(n, bool),
                  R_certified=R, t_certified=t, status="uncertified", info=info)
    if out is not None:
        ok = is_certified(f, out.lower_bound, *tol)
        info.update(out.info)
        fields.update(status="certified" if ok else "uncertified", lower_bound=out.lower_bound,
                      gap=f - out.lower_bound, certified=ok, optimum_certified=ok, certificate=out.certificate)
    return RelPoseResult(**relabelled(problem, fields, stats), solve_time_s=time.perf_counter() - t0)


def _empty(problem: Problem, method: str, status: str, t0: float, reason: str) -> RelPoseResult:
    return RelPoseResult(R=None, t=None, cost=float("nan"), status=status, method=method,
                         num_pairs=problem.num_pairs, solve_time_s=time.perf_counter() - t0,
                         info={"reason": reason})
