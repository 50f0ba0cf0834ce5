"""Fast certifiable path (issue 5): local solve on the 9x9 essential data matrix + dual certificate.

Stages: data (O(N): C_E) -> start (smallest eigenvector of C_E projected to the essential manifold,
or given starts) -> Riemannian LM on SO(3) x S^2 (O(1) per step) -> certificate of
fast_certificate.certify_local (stationarity in closed form + a tiny eigenvalue problem).
"""
from __future__ import annotations

import numpy as np

from relpose_ros.certificate.essential16 import form as ef
from relpose_ros import linalg as small_linalg
from relpose_ros.certificate.bound import Certificate
from relpose_ros.certificate.essential16.dual import bound, certify_local
from relpose_ros.local.lm import decompose_essential, refine_lm_essential
from relpose_ros.local.starts import essential_starts
from relpose_ros.certificate.shor40.pipeline import Certified


# The multiplier search continues until S is positive by this margin on the complement of the
# symmetric solutions (scaled units, trace(C_E) = 1), not merely certifying: a strictly complementary
# certificate also proves the optimum unique up to symmetry (degeneracy.certificate_solution_rank).
# Noise-free data needs it: there the first certifying multipliers are ~0 and leave S singular.
STRICT_MARGIN = 1e-10


def essential_start(CE: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear estimate from C_E (unit bearings need no Hartley normalization), decomposed."""
    _, V = small_linalg.eigh(CE)
    E = V[:, 0].reshape(3, 3, order="F")
    return decompose_essential(E)[0]


def default_starts(CE: np.ndarray):
    """The linear start, then (generated only if that one did not certify) the screened null-space
    starts of starts.essential_starts: measured there, LM from them reaches the SDP's certified
    optimum on 470/471 hard instances (2 px, N = 8, FOV 60) against 85.8% from the linear start."""
    yield essential_start(CE)
    yield from essential_starts(CE)


def essential_cost(CE: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    e = ef.lift(R, t)[1:10]
    return float(e @ CE @ e)


def solve_fast(CE: np.ndarray, starts=(), abs_tol: float = 1e-9, rel_tol: float = 1e-6,
               weights=None) -> Certified:
    """Best certified local solution over the starts (default: default_starts); stops at the first
    certified one. The bound is valid whatever happens; certification is decided by the caller."""
    s = 1.0 / max(float(np.trace(CE)), 1e-300)
    CEs = CE * s
    best = None
    for k, (R0, t0) in enumerate(starts or default_starts(CE)):
        R, t, iters = refine_lm_essential(CEs, R0, t0)
        f_s = essential_cost(CEs, R, t)
        tol = max(abs_tol * s, rel_tol * f_s)  # in the scaled units of f_s
        fc = certify_local(CEs, R, t, target=-STRICT_MARGIN)
        cand = (f_s - fc.lower_bound, R, t, f_s, fc, iters)
        if best is None or cand[0] < best[0]:
            best = cand
        if cand[0] <= tol:
            break
    _, R, t, f_s, fc, iters = best
    cert = Certificate("essential16", fc.rho / s, fc.lam / s, fc.min_eigenvalue / s, weights)
    info = {"lm_iterations": iters, "newton_iterations": fc.newton_iterations, "local_starts": k + 1,
            "certificate_null_dim": fc.null_dim}
    return Certified(R, t, f_s / s, fc.lower_bound / s, cert, info)


def verify_essential(CE: np.ndarray, cert: Certificate) -> float:
    """Lower bound recomputed from the 9x9 data matrix and the certificate's multipliers."""
    return bound(ef.objective(CE), cert.rho, np.asarray(cert.multipliers))[0]
