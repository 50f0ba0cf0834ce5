"""The fast certifiable path: local solve on the 9x9 essential data matrix + dual certificate.

Stages: data (O(N): C_E) -> start (linear estimate, then the screened null-space starts of
local.starts) -> Riemannian LM on SO(3) x S^2 (O(1) per step) -> certificate of dual.certify_local
(stationarity in closed form + a tiny eigenvalue problem).
"""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.certificate.bound import is_certified
from relpose_ros.certificate.certificate import Certificate, Formulation
from relpose_ros.certificate.essential16.dual import certify_local
from relpose_ros.certificate.outcome import Certified
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.local.starts import essential_starts
from relpose_ros.problem import essential_cost

# The multiplier search continues until S is positive by this margin on the complement of the
# symmetric solutions (scaled units, trace(C_E) = 1), not merely certifying: a strictly complementary
# certificate also proves the optimum unique up to symmetry (Certificate.solution_rank).
# Noise-free data needs it: there the first certifying multipliers are ~0 and leave S singular.
STRICT_MARGIN = 1e-10


def default_starts(CE: np.ndarray):
    """The linear start, then (generated only if that one did not certify) the screened null-space
    starts of local.starts.essential_starts."""
    yield linear_start(CE)
    yield from essential_starts(CE)


def solve_fast(CE: np.ndarray, starts=(), abs_tol: float = 1e-9, rel_tol: float = 1e-6,
               weights=None) -> Certified:
    """Best certified local solution over the starts (default: default_starts); stops at the first
    certified one. The bound is valid whatever happens; certification is decided by the caller."""
    s = linalg.trace_scale(CE)
    CEs = CE * s
    best, tried = None, 0
    for R0, t0 in starts or default_starts(CE):
        tried += 1
        R, t, iters = refine_lm_essential(CEs, R0, t0)
        f_s = essential_cost(CEs, R, t)
        fc = certify_local(CEs, R, t, target=-STRICT_MARGIN)
        cand = (f_s - fc.lower_bound, R, t, f_s, fc, iters)
        if best is None or cand[0] < best[0]:
            best = cand
        if is_certified(f_s, fc.lower_bound, abs_tol * s, rel_tol):  # in the scaled units of f_s
            break
    _, R, t, f_s, fc, iters = best
    cert = Certificate(Formulation.ESSENTIAL16, fc.rho / s, fc.lam / s, fc.min_eigenvalue / s, weights,
                       null_dim=fc.null_dim)
    info = {"lm_iterations": iters, "newton_iterations": fc.newton_iterations, "local_starts": tried}
    return Certified(R, t, f_s / s, fc.lower_bound / s, cert, info)
