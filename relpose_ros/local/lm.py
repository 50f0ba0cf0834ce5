"""Local solvers for the same objective: the seed's baselines 8pt and 8pt+eig, and the one
Riemannian Levenberg-Marquardt on SO(3) x S^2 (refine_lm_essential: the 9x9 essential data matrix
C_E, O(1) per step), used by the fast path, the SDP path's polish and the planar second-minimum test.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from relpose_ros import linalg as small_linalg
from relpose_ros.geometry.canonical import frame, to_canonical
from relpose_ros.geometry.so3 import cheirality_count, exp_so3, project_so3, skew
from relpose_ros.problem import Problem


# ---------------------------------------------------------------------------- 8-point (Longuet-Higgins)
def _hartley(p: np.ndarray):
    """Similarity T with T p having centroid 0 and mean distance sqrt(2) (homogeneous 2D points)."""
    c = p[:, :2].mean(axis=0)
    d = np.mean(np.linalg.norm(p[:, :2] - c, axis=1))
    s = np.sqrt(2.0) / max(d, 1e-12)
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def essential_linear(problem: Problem) -> np.ndarray:
    """Hartley-normalized linear estimate of E (f1^T E f2 = 0), projected to the essential manifold."""
    f1, f2, w = problem.f1, problem.f2, np.sqrt(problem.weights)
    if np.all(f1[:, 2] > 1e-3) and np.all(f2[:, 2] > 1e-3):  # image-plane points, Hartley (1997)
        p1, p2 = f1 / f1[:, 2:], f2 / f2[:, 2:]
        T1, T2 = _hartley(p1), _hartley(p2)
    else:  # bearings behind the image plane: unit bearings are already well conditioned
        p1, p2, T1, T2 = f1, f2, np.eye(3), np.eye(3)
    q1, q2 = p1 @ T1.T, p2 @ T2.T
    A = np.einsum("ni,nj->nij", q1, q2).reshape(-1, 9) * w[:, None]  # row-major vec(E): q1^T E q2
    _, _, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < 9)  # thin SVD unless N < 9
    En = Vt[-1].reshape(3, 3)
    E = T1.T @ En @ T2
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def decompose_essential(E: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 4 (R, t) with E ~ [t]x R, |t| = 1."""
    U, _, Vt = small_linalg.svd(E)
    if small_linalg.det3(U) < 0:
        U = -U
    if small_linalg.det3(Vt) < 0:
        Vt = -Vt
    W = np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]])
    t = U[:, 2]
    return [(U @ W @ Vt, t), (U @ W @ Vt, -t), (U @ W.T @ Vt, t), (U @ W.T @ Vt, -t)]


def pick_by_cheirality(problem: Problem, candidates) -> tuple[np.ndarray, np.ndarray]:
    """Candidate with the most points in front of both cameras (ties: first)."""
    counts = [cheirality_count(problem.f1, problem.f2, R, t) for R, t in candidates]
    return candidates[int(np.argmax(counts))]


def eight_point(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The seed's `8pt` baseline: linear E, essential projection, decomposition + cheirality."""
    return pick_by_cheirality(problem, decompose_essential(essential_linear(problem)))


# ---------------------------------------------------------------------------- objective on C
def m_matrix(C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """M(R) = sum w m m^T with m_ab = r^T C_ab r (seed eq. 1, supp. eq. 10)."""
    r = R.reshape(-1, order="F")
    Cb = C.reshape(3, 9, 3, 9)
    return np.einsum("i,aibj,j->ab", r, Cb, r)


def min_eig_translation(C: np.ndarray, R: np.ndarray) -> tuple[float, np.ndarray]:
    """(lambda_min(M(R)), t) with t its unit eigenvector (seed eq. 2)."""
    w, V = np.linalg.eigh(m_matrix(C, R))
    return float(w[0]), V[:, 0]


def eigensolver(C: np.ndarray, R0: np.ndarray, max_iter: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Kneip-Lynen (ICCV 2013): minimize lambda_min(M(R)) over SO(3) from R0 (BFGS on a local chart)."""
    Cb = C.reshape(3, 9, 3, 9)

    def fun(wv):
        R = R0 @ exp_so3(wv)
        lam, t = min_eig_translation(C, R)
        r = R.reshape(-1, order="F")
        Ct = np.einsum("a,aibj,b->ij", t, Cb, t)  # d lam = 2 r^T Ct dr
        g_r = 2.0 * Ct @ r
        # dr/dw_k at wv ~ vec(R [e_k]x) (first order in the chart around the current point)
        J = np.stack([(R @ skew(e)).reshape(-1, order="F") for e in np.eye(3)], axis=1)
        return lam, J.T @ g_r

    res = scipy.optimize.minimize(fun, np.zeros(3), jac=True, method="BFGS",
                                  options={"maxiter": max_iter, "gtol": 1e-14})
    R = project_so3(R0 @ exp_so3(res.x))
    return R, min_eig_translation(C, R)[1]


# ---------------------------------------------------------------------------- LM in the canonical frame
_GEN = np.stack([skew(k) for k in np.eye(3)])  # [e_k]x, the so(3) generators


def _vec(M: np.ndarray) -> np.ndarray:
    return M.T.reshape(-1)  # column-major


_E3X = _GEN[2]
_E0 = _vec(_E3X)  # e at the canonical point (R, t) = (I, e3)
# d e / d(omega, delta) at the canonical point, for R = U exp(omega) V^T, t = U normalize(e3 + delta)
_J0 = np.stack([_vec(_E3X @ G) for G in _GEN] + [_vec(_GEN[0]), _vec(_GEN[1])], axis=1)


def _second_derivatives() -> np.ndarray:
    """d^2 e / d(omega, delta)^2 at the canonical point, (9, 5, 5) (exp = I + W + W^2/2 + ...,
    normalize(e3 + delta) = e3 + delta - |delta|^2 e3 / 2 + ...)."""
    T = np.zeros((5, 5, 9))
    for k in range(3):
        for m in range(3):
            T[k, m] = _vec(_E3X @ (0.5 * (_GEN[k] @ _GEN[m] + _GEN[m] @ _GEN[k])))
        for j in range(2):
            T[3 + j, k] = T[k, 3 + j] = _vec(_GEN[j] @ _GEN[k])
    T[3, 3] = T[4, 4] = -_E0
    return np.ascontiguousarray(T.transpose(2, 0, 1))


_T2 = _second_derivatives().reshape(9, 25)


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """exp([w]x) (Rodrigues' formula on Python floats: a 3x3 in ~1 us)."""
    w0, w1, w2 = w.tolist()
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    if th2 < 1e-24:
        a, b = 1.0, 0.5
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return np.array([[1.0 - b * (w1 * w1 + w2 * w2), b * w0 * w1 - a * w2, b * w0 * w2 + a * w1],
                     [b * w0 * w1 + a * w2, 1.0 - b * (w0 * w0 + w2 * w2), b * w1 * w2 - a * w0],
                     [b * w0 * w2 - a * w1, b * w1 * w2 + a * w0, 1.0 - b * (w0 * w0 + w1 * w1)]])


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
    Cs = CE / max(float(np.trace(CE)), 1e-300)
    U, V = frame(project_so3(R), t / np.linalg.norm(t))  # a start off SO(3) x S^2 would stay off it
    mu, it = 1e-9, 0
    for it in range(max_iter):
        Cc = to_canonical(Cs, U, V)
        y = Cc @ _E0
        f = float(_E0 @ y)
        g = _J0.T @ y
        if math.sqrt(g @ g) <= grad_tol * max(1.0, math.sqrt(max(f, 0.0))):  # f may round below 0
            break
        Hgn = _J0.T @ Cc @ _J0
        Hx = Hgn + (y @ _T2).reshape(5, 5)
        while True:
            step, ok = _damped_step(Hx, g, mu)
            if not ok:  # exact Hessian indefinite here: Gauss-Newton (PSD) instead
                step, ok = _damped_step(Hgn, g, mu)
            Ew = _rodrigues(step[:3])
            N, Rn = _tilt(step[3:])
            de = (Ew.T @ N).reshape(-1) - _E0  # vec([n]x Ew) - e0 (column-major vec)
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


def _damped_step(H: np.ndarray, g: np.ndarray, mu: float) -> tuple[np.ndarray, bool]:
    """-(H + mu (diag(H) + 1e-12))^-1 g by Cholesky; ok=False if that matrix is not positive definite."""
    A = H.copy()
    A.flat[::6] += mu * (np.diag(H) + 1e-12)
    x, ok = small_linalg.spd_solve(A, g)
    return -x, ok
