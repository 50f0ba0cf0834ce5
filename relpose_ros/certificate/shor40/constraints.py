"""The redundant constraint set of the seed's QCQP (supp. §4.2-4.5), reduced once to an independent set.

With z~ = t~ (x) r~ (supp. eq. 25), a product of a quadratic form in t~ (4x4 matrix T) and one in r~
(10x10 matrix P) is the quadratic form z~^T (T (x) P) z~. All three families are of this shape:
- lifted sphere  (eq. 86): T = diag(-1, 1, 1, 1),  P = sym(e_ij) in Sym_10            (55)
- lifted SO(3)   (eq. 87): T = sym(e_ij) in Sym_4,  P = P_k, the 21 rotation forms      (210)
- rank-1 minors  (eq. 88): T = skew(e_jj') in Skew_4, P = skew(e_ii') in Skew_10        (270)
The 535 matrices span a space of dimension 505 (the 21 rotation forms hold 20 independent ones,
the seed's count: the column and row orthonormality traces coincide);
`independent_constraints()` keeps a pivoted-QR subset.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg

from relpose_ros.certificate.shor40.lifting import HOMOG, N_Z


def _sym(n: int, i: int, j: int) -> np.ndarray:
    E = np.zeros((n, n))
    E[i, j] += 0.5
    E[j, i] += 0.5
    return E


def _skew(n: int, i: int, j: int) -> np.ndarray:
    E = np.zeros((n, n))
    E[i, j] = 0.5
    E[j, i] = -0.5
    return E


def rotation_forms() -> list[np.ndarray]:
    """The 21 quadratic forms P_k (20 independent) on r~ = [1; vec(R)] defining SO(3)
    (supp. eq. 41, 44, 48)."""
    forms = []
    for i in range(3):  # columns: R^T R = I (eq. 41)
        for j in range(i, 3):
            P = np.zeros((10, 10))
            P[0, 0] = -1.0 if i == j else 0.0
            P[1:, 1:] = np.kron(_sym(3, i, j), np.eye(3))
            forms.append(P)
    for i in range(3):  # rows: R R^T = I (eq. 44)
        for j in range(i, 3):
            P = np.zeros((10, 10))
            P[0, 0] = -1.0 if i == j else 0.0
            P[1:, 1:] = np.kron(np.eye(3), _sym(3, i, j))
            forms.append(P)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # right-hand rule on columns (eq. 45-48)
        for alpha in range(3):
            forms.append(_cross_form(i, j, k, alpha))
    return forms


def _cross_form(i: int, j: int, k: int, alpha: int) -> np.ndarray:
    """Form of e_alpha . ((R e_i) x (R e_j) - R e_k) on r~ (r index 3c + row)."""
    P = np.zeros((10, 10))
    beta, gamma = (alpha + 1) % 3, (alpha + 2) % 3  # (u x v)_alpha = u_beta v_gamma - u_gamma v_beta
    ci, cj = 1 + 3 * i, 1 + 3 * j
    P[ci + beta, cj + gamma] += 0.5
    P[ci + gamma, cj + beta] -= 0.5
    P[0, 1 + 3 * k + alpha] -= 0.5
    return P + P.T


def all_constraints() -> list[np.ndarray]:
    """The 535 symmetric 40x40 matrices of supp. eq. 86-88 (each vanishes on every feasible z~)."""
    Ts = np.diag([-1.0, 1.0, 1.0, 1.0])
    mats = [np.kron(Ts, _sym(10, i, j)) for i in range(10) for j in range(i, 10)]
    mats += [np.kron(_sym(4, i, j), P) for i in range(4) for j in range(i, 4) for P in rotation_forms()]
    mats += [np.kron(_skew(4, a, b), _skew(10, i, j))
             for a in range(4) for b in range(a + 1, 4) for i in range(10) for j in range(i + 1, 10)]
    return mats


@lru_cache(maxsize=4)
def svec_indices(n: int = N_Z):
    """(rows, cols, scale) of Clarabel's PSDTriangleCone layout: upper triangle, column-major,
    off-diagonals times sqrt(2)."""
    pairs = [(r, c) for c in range(n) for r in range(c + 1)]
    r = np.array([p[0] for p in pairs])
    c = np.array([p[1] for p in pairs])
    return r, c, np.where(r == c, 1.0, np.sqrt(2.0))


def svec(M: np.ndarray) -> np.ndarray:
    """Symmetric matrix -> scaled upper-triangle vector (see svec_indices)."""
    r, c, s = svec_indices(M.shape[0])
    return M[r, c] * s


def smat(v: np.ndarray, n: int = N_Z) -> np.ndarray:
    """Inverse of svec."""
    r, c, s = svec_indices(n)
    M = np.zeros((n, n))
    M[r, c] = v / s
    M[c, r] = v / s
    return M


@lru_cache(maxsize=1)
def independent_constraints() -> np.ndarray:
    """(K, 40, 40) linearly independent subset of all_constraints() (pivoted QR; K = 505), cached."""
    mats = all_constraints()
    A = np.stack([m[np.triu_indices(N_Z)] for m in mats], axis=1)
    _, Rq, piv = scipy.linalg.qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(Rq))
    rank = int(np.sum(d > d[0] * 1e-10))
    keep = np.sort(piv[:rank])
    out = np.stack([mats[k] for k in keep])
    out.setflags(write=False)
    return out


def homogeneous_selector() -> np.ndarray:
    """E_yy: 1 at the homogeneous entry (seed eq. 14)."""
    E = np.zeros((N_Z, N_Z))
    E[HOMOG, HOMOG] = 1.0
    return E


@lru_cache(maxsize=1)
def constraint_operator():
    """(A_ops, E) with A_ops of shape (K, 1600) so that sum_k lam_k A_k = (lam @ A_ops).reshape(40, 40)."""
    cons = independent_constraints()
    ops = cons.reshape(cons.shape[0], -1).copy()
    ops.setflags(write=False)
    return ops
