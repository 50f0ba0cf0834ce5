"""Public entry point: solve_relative_pose() and verify_certificate() (GUIDE §2). No ROS imports.

    res = solve_relative_pose(f1, f2, method="sdp")
    res.R, res.t            # camera 2 in camera 1: X1 = R X2 + s t, s > 0, |t| = 1
    res.certified, res.gap  # certified only from a recomputable lower bound
    verify_certificate(f1, f2, res)  # == res.lower_bound up to rounding (~1e-14 of the cost's scale)
"""
from __future__ import annotations

import time

import numpy as np

from relpose_ros.certificate.bound import SEED_NORM_SQ, bound_from_multipliers, is_certified
from relpose_ros.degeneracy.classify import apply as apply_degeneracy
from relpose_ros.certificate.essential16.pipeline import solve_fast, verify_essential
from relpose_ros.geometry.so3 import cheirality_counts, reflect_about, symmetric_candidates
from relpose_ros.local.lm import eigensolver, eight_point
from relpose_ros.problem import MIN_PAIRS, cost_direct, data_matrix, objective_matrix, validate_bearings
from relpose_ros.result import RelPoseResult
from relpose_ros.certificate.shor40.pipeline import Certified, solve_seed_sdp

METHODS = ("sdp", "fast", "auto", "8pt", "8pt+eig")
DEFAULT_ABS_TOL = 1e-9  # the seed's tolerance (Alg. 1 step 10)
DEFAULT_REL_TOL = 1e-6  # never looser than 1e-3 (that would not be a certificate)
MAX_ABS_TOL = 1e-6  # per unit weight; looser would certify poses far above the optimum at low cost


def solve_relative_pose(f1, f2, method: str = "auto", weights=None, robust=None, *,
                        abs_tol: float = DEFAULT_ABS_TOL, rel_tol: float = DEFAULT_REL_TOL,
                        min_pairs: int = MIN_PAIRS) -> RelPoseResult:
    """Relative pose from N bearing pairs f1[i] (camera 1) <-> f2[i] (camera 2), each (N, 3).

    method: "sdp" (the seed's certified relaxation), "fast" (local solve + dual certificate of
    the 16-variable essential form, ~0.7 ms at N = 100), "auto" (default: fast, then extra local starts, then sdp;
    res.method names the path that produced the result), "8pt", "8pt+eig" (the seed's baselines).
    weights: optional per-pair non-negative weights of the squared epipolar residuals.
    abs_tol is per unit weight: the absolute gap allowed is abs_tol x the smallest positive weight
    (the seed's 1e-9 for unit weights), so rescaling all weights rescales cost, bound and tolerance
    alike, and a few heavy weights cannot loosen it. abs_tol <= 1e-6, rel_tol <= 1e-3.
    Raises ValueError on malformed input (shapes, NaN/inf, zero vectors, bad weights/method).
    Returns status "insufficient_data" below min_pairs (default 8) pairs.
    """
    t0 = time.perf_counter()
    if isinstance(min_pairs, bool) or not isinstance(min_pairs, (int, np.integer)) or min_pairs < 1:
        raise ValueError(f"min_pairs must be a positive integer, got {min_pairs!r}")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    if robust not in (None, "ransac", "gnc"):
        raise ValueError(f"unknown robust mode {robust!r}; expected None, 'ransac' or 'gnc'")
    if not 0 < rel_tol <= 1e-3 or not 0 <= abs_tol <= MAX_ABS_TOL:
        raise ValueError(f"rel_tol must be in (0, 1e-3] and abs_tol in [0, {MAX_ABS_TOL:g}]")
    problem = validate_bearings(f1, f2, weights)
    if robust is not None:  # issue 7: consensus (relpose_ros.robust.ransac), then this solver on it
        from relpose_ros.robust.ransac import run as run_robust

        return run_robust(problem, robust, lambda a, b, weights=None: solve_relative_pose(
            a, b, method, weights, abs_tol=abs_tol, rel_tol=rel_tol, min_pairs=min_pairs), weights)
    n = problem.num_pairs
    n_eff = int(np.count_nonzero(problem.weights > 0))  # zero-weight pairs carry no information
    if n_eff < max(min_pairs, MIN_PAIRS if method.startswith("8pt") else 5):
        return _empty(method, n, "insufficient_data", t0,
                      f"{n_eff} pairs with positive weight < minimum {max(min_pairs, 5)}")
    abs_tol = abs_tol * problem.weight_unit  # in the cost's units
    if method in ("fast", "auto"):  # the 27x27 seed data matrix only if the SDP fallback runs
        return _solve_fast_or_fallback(problem, method, t0, abs_tol, rel_tol, weights)
    C = data_matrix(problem)
    R8, t8 = eight_point(problem)
    if method == "8pt":
        return _result(problem, C, R8, t8, None, method, t0)
    if method == "8pt+eig":
        R, t = eigensolver(C, R8)
        return _result(problem, C, R, t, None, method, t0)
    try:
        out = solve_seed_sdp(C, problem.essential_data, extra_starts=symmetric_candidates(R8, t8),
                             weights=_w(weights, problem),
                             abs_tol=abs_tol, rel_tol=rel_tol)
    except Exception as exc:  # Clarabel numerical failure: report, never certify
        res = _result(problem, C, R8, t8, None, method, t0)
        return _replace(res, status="solver_failure", info={"error": repr(exc)})
    return _result(problem, C, out.R, out.t, out, "sdp", t0, abs_tol, rel_tol)


def verify_certificate(f1, f2, res: RelPoseResult) -> float:
    """Recompute the lower bound from the data and res.certificate alone (GUIDE §3)."""
    cert = res.certificate
    if cert is None:
        raise ValueError("result carries no certificate")
    f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
    if res.inliers is not None:
        f1, f2 = f1[res.inliers], f2[res.inliers]
    problem = validate_bearings(f1, f2, cert.weights)
    if cert.formulation == "essential16":
        return verify_essential(problem.essential_data, cert)
    if cert.formulation != "seed40":
        raise ValueError(f"unknown certificate formulation {cert.formulation!r}")
    Q0 = objective_matrix(data_matrix(problem))
    return bound_from_multipliers(Q0, cert.rho, np.asarray(cert.multipliers), SEED_NORM_SQ)[0]


# ------------------------------------------------------------------------------------------ helpers
def _solve_fast_or_fallback(problem, method, t0, abs_tol, rel_tol, weights):
    """fast: one local solve + certificate. auto: that, then extra starts (8pt, its reflection,
    random rotations), then the seed's SDP; res.method says which path produced the result."""
    CE = problem.essential_data
    w = _w(weights, problem)
    out = solve_fast(CE, abs_tol=abs_tol, rel_tol=rel_tol, weights=w)
    res = _result(problem, None, out.R, out.t, out, "fast", t0, abs_tol, rel_tol)
    tight = (min(abs_tol, DEFAULT_ABS_TOL * problem.weight_unit), min(rel_tol, DEFAULT_REL_TOL))
    if method == "fast" or _settled(res, *tight):
        return res
    starts = _extra_starts(problem, out.R, out.t)
    out2 = solve_fast(CE, starts=starts, abs_tol=abs_tol, rel_tol=rel_tol, weights=w)
    res2 = _result(problem, None, out2.R, out2.t, out2, "fast+starts", t0, abs_tol, rel_tol)
    if _settled(res2, *tight):
        return res2
    C = data_matrix(problem)
    try:
        sdp = solve_seed_sdp(C, CE, extra_starts=[(out2.R, out2.t), (out.R, out.t)], weights=w,
                             abs_tol=abs_tol, rel_tol=rel_tol)
    except Exception as exc:  # keep the best local answer, uncertified
        return _replace(res2, info=dict(res2.info, sdp_error=repr(exc)))
    return _result(problem, C, sdp.R, sdp.t, sdp, "sdp", t0, abs_tol, rel_tol)


def _settled(res, abs_tol: float, rel_tol: float) -> bool:
    """Certified, or degenerate at an optimum certified at the default tolerances or tighter (a
    degenerate label on an uncertified local minimum is not final: a better minimum may be found;
    a loose user tolerance must not stop the search there either)."""
    if res.certified:
        return True
    return bool(res.info.get("optimum_certified")) and is_certified(res.cost, res.lower_bound, abs_tol, rel_tol)


def _extra_starts(problem, R, t, n_random: int = 4):
    """Local starts for a second try: 8pt, the reflected rotation, seeded random rotations."""
    from scipy.spatial.transform import Rotation

    R8, t8 = eight_point(problem)
    starts = [(R8, t8), (reflect_about(t) @ R, t)]
    rots = Rotation.random(n_random, random_state=12345).as_matrix()
    return starts + [(Rr @ R, t) for Rr in rots]


def _w(weights, problem):
    return None if weights is None else problem.weights.copy()


def _disambiguate(problem, R, t):
    """The 4 symmetric candidates and the one with most points in front of both cameras."""
    cands = symmetric_candidates(R, t)  # (R, t), (R, -t), (P_t R, t), (P_t R, -t)
    counts = [*cheirality_counts(problem.f1, problem.f2, R, t),
              *cheirality_counts(problem.f1, problem.f2, cands[2][0], t)]
    return tuple(cands), cands[int(np.argmax(counts))], max(counts)


def _result(problem, C, R, t, cert: Certified | None, method, t0, abs_tol=DEFAULT_ABS_TOL,
            rel_tol=DEFAULT_REL_TOL) -> RelPoseResult:
    cands, (R, t), n_front = _disambiguate(problem, R, t)
    f = cost_direct(problem, R, t)  # from the bearings: no cancellation in a quadratic form
    info = {"cheirality_inliers": n_front}
    if cert is None:
        return apply_degeneracy(problem, C, RelPoseResult(
            R, t, f, None, None, False, "uncertified", method, cands, problem.num_pairs,
            np.ones(problem.num_pairs, bool), time.perf_counter() - t0, None, info))
    info.update(cert.info)
    ok = is_certified(f, cert.lower_bound, abs_tol, rel_tol)
    info["optimum_certified"] = ok  # before any degeneracy relabelling
    return apply_degeneracy(problem, C, RelPoseResult(
        R, t, f, cert.lower_bound, f - cert.lower_bound, ok, "certified" if ok else "uncertified",
        method, cands, problem.num_pairs, np.ones(problem.num_pairs, bool), time.perf_counter() - t0,
        cert.certificate, info))


def _empty(method, n, status, t0, reason):
    return RelPoseResult(None, None, float("nan"), None, None, False, status, method, (), n, None,
                         time.perf_counter() - t0, None, {"reason": reason})


def _replace(res: RelPoseResult, **kw) -> RelPoseResult:
    import dataclasses

    return dataclasses.replace(res, **kw)
