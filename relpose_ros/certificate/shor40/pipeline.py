"""The seed's Alg. 1 as named stages: relaxation -> recovery -> refinement -> certificate.

All numbers inside are computed on the scaled objective s*Q0 (s = 1/trace(C), so the SDP is O(1));
the reported cost, bound and multipliers are unscaled.
"""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.certificate import bound
from relpose_ros.certificate.certificate import Certificate, Formulation
from relpose_ros.certificate.outcome import Certified
from relpose_ros.certificate.shor40.lifting import NORM_SQ, objective_matrix
from relpose_ros.certificate.shor40.multipliers import certificate_matrix, polish_multipliers
from relpose_ros.certificate.shor40.recovery import candidates_from_moment
from relpose_ros.certificate.shor40.sdp import solve_relaxation
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_cost


def best_candidate(CE: np.ndarray, cands) -> tuple[np.ndarray, np.ndarray]:
    costs = [essential_cost(CE, R, t) for R, t in cands]
    return cands[int(np.argmin(costs))]


def certify_multipliers(C: np.ndarray, CE: np.ndarray, R: np.ndarray, t: np.ndarray, rho_lams,
                        weights=None) -> Certified:
    """Best valid bound over several (rho, lam) in scaled units, after polishing each on (R, t)."""
    s = linalg.trace_scale(C)
    Q0s = objective_matrix(C) * s
    f_s = essential_cost(CE, R, t) * s
    best = None
    for rho, lam in rho_lams:
        for r_, l_ in ((rho, lam), (f_s, polish_multipliers(Q0s, lam, R, t, f_s))):
            ev = np.linalg.eigvalsh(certificate_matrix(Q0s, r_, l_))
            lb = bound.lower_bound(r_, ev, NORM_SQ)
            if best is None or lb > best[0]:
                best = (lb, float(ev[0]), r_, l_)
    lb, lmin, rho, lam = best
    cert = Certificate(Formulation.SEED40, rho / s, lam / s, lmin / s, weights)
    return Certified(R, t, f_s / s, lb / s, cert, {})


def _retry_factors(C: np.ndarray) -> tuple[float, ...]:
    """Objective scalings tried in turn (relative to trace(C) = 1): Clarabel stalled at 1-3% relative
    gap on some real pairs with trace scaling and converged with lambda_max scaling or x100
    (docs/bench_sdp.md)."""
    return (1.0, float(np.trace(C) / max(np.linalg.eigvalsh(C)[-1], 1e-300)), 100.0)


def solve_seed_sdp(C: np.ndarray, CE: np.ndarray, extra_starts=(), weights=None, tol: float = 1e-11,
                   abs_tol: float = 1e-9, rel_tol: float = 1e-6) -> Certified:
    """Seed Alg. 1: SDP, recovery of candidates (plus extra_starts), LM refinement, certificate.
    C: the seed's 27x27 data matrix; CE: the same data as the 9x9 essential data matrix (the LM's).
    A return whose bound does not certify is retried with other objective scalings; the tightest
    valid bound is kept."""
    s = linalg.trace_scale(C)
    best = None
    for attempt, k in enumerate(_retry_factors(C)):
        sol = solve_relaxation(objective_matrix(C) * (s * k), tol=tol)
        R, t = best_candidate(CE, candidates_from_moment(sol.Z) + list(extra_starts))
        R, t, _ = refine_lm_essential(CE, R, t, grad_tol=1e-15)  # tighter than the fast path: the SDP costs more
        out = certify_multipliers(C, CE, R, t, [(sol.rho / k, sol.lam / k)], weights)
        ev = np.linalg.eigvalsh(sol.Z)[::-1]
        info = {"sdp_status": sol.status, "sdp_iterations": sol.iterations,
                "sdp_value": sol.rho / (s * k), "sdp_attempts": attempt + 1,
                "moment_rank": int(np.sum(ev > 1e-6 * ev[0])), "moment_eigenvalues": ev[:6].tolist()}
        out = Certified(out.R, out.t, out.cost, out.lower_bound, out.certificate, info)
        if best is None or out.cost - out.lower_bound < best.cost - best.lower_bound:
            best = out
        if bound.is_certified(best.cost, best.lower_bound, abs_tol, rel_tol):
            break
    return best
