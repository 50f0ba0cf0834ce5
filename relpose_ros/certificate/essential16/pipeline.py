"""The fast certifiable path: local solve on the 9x9 essential data matrix + dual certificate.

Stages: data (O(N): C_E) -> start (linear estimate, then the screened null-space starts of
local.starts) -> Riemannian LM on SO(3) x S^2 (O(1) per step) -> certificate of dual.certify_local
(stationarity in closed form + a tiny eigenvalue problem).
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from relpose_ros import linalg
from relpose_ros.certificate.bound import is_certified
from relpose_ros.certificate.certificate import Certificate, Formulation
from relpose_ros.certificate.essential16.dual import (MAX_NEWTON_STEPS, FastCertificate, certify_local,
                                                      fast_certificate, kernel_constants)
from relpose_ros.certificate.outcome import Certified
from relpose_ros.compiled import fast_solve as compiled_fast
from relpose_ros.compiled import geometry as compiled_geometry
from relpose_ros.geometry.canonical import E0, J0, T2
from relpose_ros.geometry.essential import W
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import LM_GRAD_TOL, LM_MAX_ITER, refine_lm_essential
from relpose_ros.local.starts import essential_starts
from relpose_ros.problem import WEIGHT_RANGE, Problem, checked_arrays, essential_cost, raise_if_invalid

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
    lam2 = s * compiled_geometry.data_spectrum(np.ascontiguousarray(CE, dtype=float))[1]  # as the fused kernel
    best, tried = None, 0
    for R0, t0 in starts or default_starts(CE):
        tried += 1
        R, t, iters = refine_lm_essential(CEs, R0, t0, scaled=True)
        f_s = essential_cost(CEs, R, t)
        fc = certify_local(CEs, R, t, target=-STRICT_MARGIN, lam2=lam2)
        cand = (f_s - fc.lower_bound, R, t, f_s, fc, iters)
        if best is None or cand[0] < best[0]:
            best = cand
        if is_certified(f_s, fc.lower_bound, abs_tol * s, rel_tol):  # in the scaled units of f_s
            break
    _, R, t, f_s, fc, iters = best
    return _outcome(R, t, f_s, fc, s, weights, iters, tried)


def _outcome(R, t, f_s: float, fc: FastCertificate, s: float, weights, iters: int, tried: int) -> Certified:
    """The solve in the data's units (f_s, fc on C_E scaled by s)."""
    cert = Certificate(Formulation.ESSENTIAL16, fc.rho / s, fc.lam / s, fc.min_eigenvalue / s, weights,
                       null_dim=fc.null_dim)
    info = {"lm_iterations": iters, "newton_iterations": fc.newton_iterations, "local_starts": tried}
    return Certified(R, t, f_s / s, fc.lower_bound / s, cert, info)


class FusedSolve(NamedTuple):
    """solve_fast_fused's answer. out: the first start's solve (as solve_fast returns it) when that
    start certified, else None (the caller runs solve_fast with the other starts, or the problem
    has fewer pairs than asked for: too_few). The rest refers to out's pose: candidates its 4
    symmetric copies (seed eq. 21), choice the cheirality vote's index into them, n_front its
    pairs in front of both cameras, cost the epipolar cost from the bearings there, parallax
    (R_o, S_rot, S_epi, lambda_2 / lambda_1 of M) and homography (H, S_hom, its largest weighted
    term; None below 9 pairs)
    the degeneracy statistics at the chosen candidate (degeneracy.classify)."""

    problem: Problem
    too_few: bool
    out: Certified | None = None
    candidates: tuple = ()
    choice: int = 0
    n_front: int = 0
    cost: float = float("nan")
    parallax: tuple | None = None
    homography: tuple | None = None


@lru_cache(maxsize=1)
def _fused_constants() -> tuple:
    """compiled.fast_solve's arguments after `need` (they do not change between calls), packed in
    its K_ order: W, E0, J0, T2, then certify's constants (kernel_constants), then the scalars."""
    (_, P_ij, P_v, N, W_ij, W_v, A0_ij, A0_v, dirs, dirs_ij, dirs_v, B, nu_iso, A_ij, A_v, coef_ij,
     coef_v) = kernel_constants()
    scalars = (*WEIGHT_RANGE, LM_MAX_ITER, LM_GRAD_TOL, -STRICT_MARGIN, MAX_NEWTON_STEPS)
    floats = (W, E0, J0, T2, P_v, N, W_v, A0_v, dirs, dirs_v, B, nu_iso, A_v, coef_v, scalars)
    return compiled_fast.pack_constants(floats, (P_ij, W_ij, A0_ij, dirs_ij, A_ij, coef_ij))


def solve_fast_fused(f1, f2, weights, need: int, abs_tol: float, rel_tol: float) -> FusedSolve:
    """validate_bearings, the first start of solve_fast, the cheirality vote and the degeneracy
    statistics in one compiled call (compiled.fast_solve). abs_tol per unit weight (core's
    convention); ValueError on invalid input as validate_bearings. need: the fewest pairs with
    positive weight to solve at all."""
    f1, f2, w = checked_arrays(f1, f2, weights)
    cf = compiled_fast
    c = np.ascontiguousarray
    out, u1, u2, C = cf.fast_solve(c(f1), c(f2), c(w), need, *_fused_constants())
    v = out[:cf.N_SCALARS].tolist()
    status = int(v[cf.STATUS])
    raise_if_invalid(status if status != cf.TOO_FEW else 0, v[cf.W_MIN], v[cf.W_MAX])
    n_eff = int(v[cf.N_EFF])
    problem = Problem.from_pass(u1, u2, w, C, n_eff, v[cf.W_MIN] if n_eff else 1.0)
    if status == cf.TOO_FEW:
        return FusedSolve(problem, True)
    s = v[cf.SCALE]
    f_s = v[cf.COST_SCALED]
    fc = fast_certificate(v[cf.RHO], out[cf.LAM_AT:], out[cf.EV_AT:cf.LAM_AT], int(v[cf.NEWTON_ITERS]))
    if not is_certified(f_s, fc.lower_bound, abs_tol * problem.weight_unit * s, rel_tol):
        return FusedSolve(problem, False)
    Rs, ts = out[cf.R_AT:cf.T_AT].reshape(4, 3, 3), out[cf.T_AT:cf.RO_AT].reshape(4, 3)
    cands = ((Rs[0], ts[0]), (Rs[1], ts[1]), (Rs[2], ts[2]), (Rs[3], ts[3]))
    first = _outcome(Rs[0], ts[0], f_s, fc, s, None if weights is None else w.copy(), int(v[cf.LM_ITERS]), 1)
    homography = (out[cf.H_AT:cf.EV_AT].reshape(3, 3), v[cf.S_HOM], v[cf.H_MAX]) if n_eff >= 9 else None
    parallax = (out[cf.RO_AT:cf.H_AT].reshape(3, 3), v[cf.S_ROT], v[cf.S_EPI], v[cf.EIG_RATIO])
    return FusedSolve(problem, False, first, cands, int(v[cf.CHOICE]), int(v[cf.N_FRONT]), v[cf.COST], parallax,
                      homography)
