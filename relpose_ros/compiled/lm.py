"""The Riemannian Levenberg-Marquardt on SO(3) x S^2 for e^T C_E e (local.lm documents the method):
each step is one 9x9 congruence into the canonical frame and a 5x5 damped solve."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import (congruence, exp_so3, frame, is_rotation, kron_vu, matmul, matvec, project_so3,
                                        spd_solve, vecmat)
from relpose_ros.compiled.jit import kernel


@kernel
def _tilt(d0, d1):
    """([n]x^T, Rn): n = normalize(e3 + (d0, d1, 0)), Rn the rotation about e3 x n taking e3 to n."""
    c = 1.0 / math.sqrt(1.0 + d0 * d0 + d1 * d1)
    a, b = d0 * c, d1 * c
    s = 1.0 / (1.0 + c)
    Rn = np.array([[1.0 - s * a * a, -s * a * b, a], [-s * a * b, 1.0 - s * b * b, b], [-a, -b, c]])
    Nt = np.array([[0.0, c, -b], [-c, 0.0, a], [b, -a, 0.0]])
    return Nt, Rn


@kernel
def _damped_step(H, g, mu):
    """-(H + mu (diag(H) + 1e-12))^-1 g by Cholesky; ok False if not positive definite."""
    A = H.copy()
    for i in range(A.shape[0]):
        A[i, i] += mu * (H[i, i] + 1e-12)
    x, ok = spd_solve(A, g)
    return -x, ok


@kernel
def refine_lm(Cs, R, t, E0, J0, T2, max_iter, grad_tol):
    """(R, t, iterations) of local.lm.refine_lm_essential on Cs, the data matrix scaled to unit
    trace by the caller; E0, J0, T2 the canonical-frame constants (geometry.canonical). R is
    projected onto SO(3) unless it is a rotation to rounding already."""
    tn = t / math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    U, V = frame(R if is_rotation(R, 1e-14) else project_so3(R), tn)
    mu, it = 1e-9, 0
    J0t = np.ascontiguousarray(J0.T)
    done = False
    for it in range(max_iter):
        Cc = congruence(Cs, kron_vu(U, V))
        y = matvec(Cc, E0)
        f = E0 @ y
        g = matvec(J0t, y)
        if math.sqrt(g @ g) <= grad_tol * max(1.0, math.sqrt(max(f, 0.0))):
            done = True
            break
        Hgn = congruence(Cc, J0)
        Hx = Hgn + vecmat(y, T2).reshape(5, 5)
        df = math.inf
        while True:
            step, ok = _damped_step(Hx, g, mu)
            if not ok:  # exact Hessian indefinite here: Gauss-Newton (PSD) instead
                step, ok = _damped_step(Hgn, g, mu)
            if ok:
                Ew = exp_so3(step[0], step[1], step[2])
                Nt, Rn = _tilt(step[3], step[4])
                de = matmul(np.ascontiguousarray(Ew.T), Nt).reshape(9) - E0  # vec([n]x Ew) - e0 (column-major)
                df = 2.0 * (de @ y) + de @ matvec(Cc, de)  # f_new - f without cancellation
            else:
                df = math.inf
            if df <= 0.0 or mu > 1e8:
                break
            mu *= 10.0
        if not df <= 0.0:  # no decrease (or NaN): stop at the current point
            done = True
            break
        U = matmul(U, Rn)
        V = matmul(matmul(V, np.ascontiguousarray(Ew.T)), Rn)
        mu = max(mu / 10.0, 1e-12)
        if -df <= 1e-16 * max(f, 1e-300) and step @ step < 1e-24:
            it += 1
            done = True
            break
    if not done:
        it = max_iter
    return matmul(U, np.ascontiguousarray(V.T)), U[:, 2].copy(), it
