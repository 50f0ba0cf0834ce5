"""The one Riemannian Levenberg-Marquardt on SO(3) x S^2 for e^T C_E e, e = vec([t]x R), used by
the fast path, the SDP path's polish and the planar second-minimum test."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros import linalg
from relpose_ros.geometry.canonical import E0, J0, T2, frame, to_canonical
from relpose_ros.geometry.so3 import exp_so3, project_so3


def _tilt(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """([n]x^T, Rn): n = normalize(e3 + delta), Rn the rotation about e3 x n taking e3 to n."""
    d0, d1 = d.tolist()
    c = 1.0 / math.sqrt(1.0 + d0 * d0 + d1 * d1)
    a, b = d0 * c, d1 * c  # n = (a, b, c); k = e3 x n = (-b, a, 0), Rn = I + [k]x + [k]x^2 / (1 + c)
    s = 1.0 / (1.0 + c)
    Rn = np.array([[1.0 - s * a * a, -s * a * b, a], [-s * a * b, 1.0 - s * b * b, b], [-a, -b, c]])
    return np.array([[0.0, c, -b], [-c, 0.0, a], [b, -a, 0.0]]), Rn  # [n]x^T


def refine_lm_essential(CE: np.ndarray, R: np.ndarray, t: np.ndarray, max_iter: int = 50,
                        grad_tol: float = 1e-13):
    """Levenberg-Marquardt on SO(3) x S^2 for e^T C_E e, e = vec([t]x R), on the 9x9 essential data
    matrix, stepping in the canonical frame (canonical.py): there the Jacobian and the second
    derivatives of e are constants, so each step is one 9x9 congruence and a 5x5 system (exact
    Hessian when positive definite, Gauss-Newton otherwise; LAPACK called directly, the 5x5 sizes
    make numpy's wrappers the cost). O(1) per step; the gradient tolerance is in trace-normalized
    units. The start is projected onto SO(3) x S^2; then R = U V^T stays orthonormal to rounding
    (products of rotations). Returns (R, t, iters)."""
    Cs = CE * linalg.trace_scale(CE)
    U, V = frame(project_so3(R), t / np.linalg.norm(t))  # a start off SO(3) x S^2 would stay off it
    mu, it = 1e-9, 0
    for it in range(max_iter):
        Cc = to_canonical(Cs, U, V)
        y = Cc @ E0
        f = float(E0 @ y)
        g = J0.T @ y
        if math.sqrt(g @ g) <= grad_tol * max(1.0, math.sqrt(max(f, 0.0))):  # f may round below 0
            break
        Hgn = J0.T @ Cc @ J0
        Hx = Hgn + (y @ T2).reshape(5, 5)
        while True:
            step, ok = damped_step(Hx, g, mu)
            if not ok:  # exact Hessian indefinite here: Gauss-Newton (PSD) instead
                step, ok = damped_step(Hgn, g, mu)
            Ew = exp_so3(step[:3])
            N, Rn = _tilt(step[3:])
            de = (Ew.T @ N).reshape(-1) - E0  # vec([n]x Ew) - e0 (column-major vec)
            df = float(2.0 * (de @ y) + de @ Cc @ de)  # f_new - f without cancellation
            if df <= 0.0 or mu > 1e8:
                break
            mu *= 10.0
        if not df <= 0.0:  # no decrease (or NaN): stop at the current point
            break
        U, V = U @ Rn, V @ Ew.T @ Rn
        mu = max(mu / 10.0, 1e-12)
        if -df <= 1e-16 * max(f, 1e-300) and step @ step < 1e-24:
            it += 1
            break
    else:
        it = max_iter
    return U @ V.T, U[:, 2].copy(), it


def damped_step(H: np.ndarray, g: np.ndarray, mu: float) -> tuple[np.ndarray, bool]:
    """-(H + mu (diag(H) + 1e-12))^-1 g by Cholesky; ok=False if that matrix is not positive definite."""
    A = H.copy()
    A.flat[::6] += mu * (np.diag(H) + 1e-12)
    x, ok = linalg.spd_solve(A, g)
    return -x, ok
