"""The one Riemannian Levenberg-Marquardt on SO(3) x S^2 for e^T C_E e, e = vec([t]x R), used by
the fast path, the SDP path's polish and the planar second-minimum test."""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.compiled import lm as compiled_lm
from relpose_ros.geometry.canonical import E0, J0, T2


LM_MAX_ITER = 50
LM_GRAD_TOL = 1e-13  # trace-normalized units


def refine_lm_essential(CE: np.ndarray, R: np.ndarray, t: np.ndarray, max_iter: int = LM_MAX_ITER,
                        grad_tol: float = LM_GRAD_TOL, scaled: bool = False):
    """Levenberg-Marquardt on SO(3) x S^2 for e^T C_E e, e = vec([t]x R), on the 9x9 essential data
    matrix, stepping in the canonical frame (canonical.py): there the Jacobian and the second
    derivatives of e are constants, so each step is one 9x9 congruence and a 5x5 system (exact
    Hessian when positive definite, Gauss-Newton otherwise), compiled (relpose_ros.compiled.lm).
    O(1) per step; the gradient tolerance is in trace-normalized units (C_E is scaled to unit trace
    first unless scaled says it is already). The start is projected onto SO(3) x S^2; then
    R = U V^T stays orthonormal to rounding (products of rotations). Returns (R, t, iters)."""
    CE = np.asarray(CE, dtype=float)
    Cs = CE if scaled else CE * linalg.trace_scale(CE)
    return compiled_lm.refine_lm(np.ascontiguousarray(Cs), np.ascontiguousarray(R, dtype=float),
                                 np.ascontiguousarray(t, dtype=float), E0, J0, T2, int(max_iter), float(grad_tol))


def damped_step(H: np.ndarray, g: np.ndarray, mu: float) -> tuple[np.ndarray, bool]:
    """-(H + mu (diag(H) + 1e-12))^-1 g by Cholesky; ok=False if that matrix is not positive definite."""
    A = H.copy()
    A.flat[::6] += mu * (np.diag(H) + 1e-12)
    x, ok = linalg.spd_solve(A, g)
    return -x, ok
