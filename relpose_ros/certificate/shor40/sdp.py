"""Shor's relaxation of the seed's QCQP (seed eq. 12-14), solved with Clarabel in its dual form.

Clarabel solves  min q^T x  s.t.  A x + s = b,  s in PSD(40).  We pass the dual SDP
    max rho  s.t.  S(rho, lam) = Q0 - rho E_yy + sum_k lam_k Q_k  PSD,
with x = (rho, lam) and s = svec(S). The cone's dual variable is svec(Z) of the primal (12-14):
stationarity gives Z_yy = 1 and tr(Q_k Z) = 0. Constraint data are built once (they do not
depend on the bearings); per call only b = svec(Q0) changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import clarabel
import numpy as np
import scipy.sparse as sp

from relpose_ros.certificate.shor40.constraints import homogeneous_selector, independent_constraints, smat, svec
from relpose_ros.certificate.shor40.lifting import N_Z


@dataclass(frozen=True)
class SdpSolution:
    Z: np.ndarray  # primal 40x40 moment matrix
    rho: float  # dual value (lower bound before any check), in the units of the Q0 passed in
    lam: np.ndarray  # multipliers of the independent constraints
    status: str  # Clarabel's status string (information only, never a certificate)
    iterations: int


@lru_cache(maxsize=1)
def _dual_operator() -> sp.csc_matrix:
    cons = independent_constraints()
    cols = [svec(homogeneous_selector())] + [-svec(Q) for Q in cons]
    A = np.stack(cols, axis=1)
    A[np.abs(A) < 1e-15] = 0.0
    return sp.csc_matrix(A)


def _settings(tol: float, max_iter: int) -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = max_iter
    s.tol_gap_abs = tol
    s.tol_gap_rel = tol
    s.tol_feas = tol
    s.tol_ktratio = 1e-8
    s.reduced_tol_gap_abs = 1e-8
    s.reduced_tol_gap_rel = 1e-8
    s.reduced_tol_feas = 1e-8
    return s


def solve_relaxation(Q0: np.ndarray, tol: float = 1e-11, max_iter: int = 200) -> SdpSolution:
    """Solve the relaxation for a (preferably scaled to O(1)) objective matrix Q0."""
    A = _dual_operator()
    n = A.shape[1]
    P = sp.csc_matrix((n, n))
    q = np.zeros(n)
    q[0] = -1.0
    b = svec(Q0)
    solver = clarabel.DefaultSolver(P, q, A, b, [clarabel.PSDTriangleConeT(N_Z)], _settings(tol, max_iter))
    sol = solver.solve()
    x = np.asarray(sol.x)
    return SdpSolution(Z=smat(np.asarray(sol.z)), rho=float(x[0]), lam=x[1:].copy(),
                       status=str(sol.status), iterations=int(sol.iterations))
