"""Small dense linear algebra for the kernels: 3x3 rotations, the canonical-frame congruence and a
Cholesky solve that reports failure instead of raising (the damped steps and the barrier test it)."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.eigen import eigh_small
from relpose_ros.compiled.jit import kernel


@kernel
def det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@kernel
def matmul(A, B):
    """A B with explicit loops (numba's @ calls BLAS: its per-call cost dominates at 3x3 and 9x9)."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for p in range(k):
            a = A[i, p]
            for j in range(m):
                C[i, j] += a * B[p, j]
    return C


@kernel
def matmul_tn(A, B):
    """A^T B with explicit loops."""
    k, n = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for p in range(k):
        for i in range(n):
            a = A[p, i]
            for j in range(m):
                C[i, j] += a * B[p, j]
    return C


@kernel
def matvec(A, x):
    """A x with explicit loops."""
    n, k = A.shape
    y = np.empty(n)
    for i in range(n):
        acc = 0.0
        for p in range(k):
            acc += A[i, p] * x[p]
        y[i] = acc
    return y


@kernel
def vecmat(x, A):
    """x^T A (A's rows weighted by x) with explicit loops."""
    k, m = A.shape
    y = np.zeros(m)
    for p in range(k):
        xp = x[p]
        for j in range(m):
            y[j] += xp * A[p, j]
    return y


# Sparse constants: a matrix of the canonical frame as its nonzeros, (row, column) pairs ij in
# row-major order and their values v (certificate.essential16.dual._nonzeros). Each product below
# adds the same terms in the same order as its dense counterpart above, only without the exact
# zeros: the results are the same numbers.
@kernel
def sparse_matvec(ij, v, x, n):
    """A x for A (n, len(x)) given by its nonzeros (matvec's sums)."""
    y = np.zeros(n)
    for r in range(v.shape[0]):
        y[ij[r, 0]] += v[r] * x[ij[r, 1]]
    return y


@kernel
def sparse_vecmat(x, ij, v, m):
    """x^T A for A (len(x), m) given by its nonzeros (vecmat's sums)."""
    y = np.zeros(m)
    for r in range(v.shape[0]):
        y[ij[r, 1]] += x[ij[r, 0]] * v[r]
    return y


@kernel
def sparse_congruence(C, ij, v, m):
    """K^T C K for K (n, m) given by its nonzeros (congruence's sums)."""
    n = C.shape[0]
    T = np.zeros((n, m))
    for p in range(n):
        for r in range(v.shape[0]):
            T[p, ij[r, 1]] += C[p, ij[r, 0]] * v[r]
    out = np.zeros((m, m))
    for r in range(v.shape[0]):
        p, a, k = ij[r, 0], ij[r, 1], v[r]
        for b in range(m):
            out[a, b] += k * T[p, b]
    return out


@kernel
def is_rotation(R, tol):
    """max |R^T R - I| <= tol and det(R) > 0."""
    for i in range(3):
        for j in range(3):
            d = R[0, i] * R[0, j] + R[1, i] * R[1, j] + R[2, i] * R[2, j] - (1.0 if i == j else 0.0)
            if not abs(d) <= tol:
                return False
    return det3(R) > 0.0


@kernel
def _cross_into(A, i, j, k):
    """Column k of A := column i x column j."""
    A[0, k] = A[1, i] * A[2, j] - A[2, i] * A[1, j]
    A[1, k] = A[2, i] * A[0, j] - A[0, i] * A[2, j]
    A[2, k] = A[0, i] * A[1, j] - A[1, i] * A[0, j]


@kernel
def proper_svd3(M):
    """(U, V), both rotations, with M = U diag(s1, s2, +-s3) V^T, s1 >= s2 >= s3 >= 0 (the sign of
    the last is det M's): v1, v2 the leading eigenvectors of M^T M (compiled.eigen, no LAPACK call),
    u_i = M v_i / s_i orthonormalized, v3 = v1 x v2, u3 = u1 x u2. Squaring M leaves v1, v2 inexact
    only within the span of close singular values, which U diag V^T does not see. Falls back to
    LAPACK's SVD when s2 <= 1e-6 s1 (u2 would be rounding)."""
    G = matmul_tn(M, M)
    ev, Q = eigh_small(G)
    V = np.empty((3, 3))
    U = np.empty((3, 3))
    if not ev[1] > 1e-12 * ev[2]:  # s2 / s1 <= 1e-6 (or not finite)
        Ul, _, Vt = np.linalg.svd(np.ascontiguousarray(M))
        for i in range(3):
            for j in range(2):
                U[i, j], V[i, j] = Ul[i, j], Vt[j, i]
    else:
        for c in range(2):  # descending: eigenvectors 2 and 1
            for i in range(3):
                V[i, c] = Q[i, 2 - c]
        for c in range(2):
            for i in range(3):
                U[i, c] = M[i, 0] * V[0, c] + M[i, 1] * V[1, c] + M[i, 2] * V[2, c]
    _orthonormal_pair(U)
    _orthonormal_pair(V)
    _cross_into(U, 0, 1, 2)
    _cross_into(V, 0, 1, 2)
    return U, V


@kernel
def _orthonormal_pair(A):
    """Gram-Schmidt on the first two columns of A (3x3), in place."""
    n0 = math.sqrt(A[0, 0] ** 2 + A[1, 0] ** 2 + A[2, 0] ** 2)
    for i in range(3):
        A[i, 0] /= n0
    d = A[0, 0] * A[0, 1] + A[1, 0] * A[1, 1] + A[2, 0] * A[2, 1]
    for i in range(3):
        A[i, 1] -= d * A[i, 0]
    n1 = math.sqrt(A[0, 1] ** 2 + A[1, 1] ** 2 + A[2, 1] ** 2)
    for i in range(3):
        A[i, 1] /= n1


@kernel
def project_so3(M):
    """Closest rotation in Frobenius norm (SVD with det fix: U diag(1, 1, det) V^T), as
    geometry.so3.project_so3."""
    U, V = proper_svd3(np.ascontiguousarray(M))
    return matmul(U, np.ascontiguousarray(V.T))


@kernel
def exp_so3(w0, w1, w2):
    """exp([w]x) by Rodrigues' formula."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    if th2 < 1e-24:
        a, b = 1.0, 0.5
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - b * (w1 * w1 + w2 * w2)
    R[0, 1] = b * w0 * w1 - a * w2
    R[0, 2] = b * w0 * w2 + a * w1
    R[1, 0] = b * w0 * w1 + a * w2
    R[1, 1] = 1.0 - b * (w0 * w0 + w2 * w2)
    R[1, 2] = b * w1 * w2 - a * w0
    R[2, 0] = b * w0 * w2 - a * w1
    R[2, 1] = b * w1 * w2 + a * w0
    R[2, 2] = 1.0 - b * (w0 * w0 + w1 * w1)
    return R


@kernel
def log_so3(R):
    """Rotation vector of R (geometry.so3.log_so3): the same three branches (near 0, near pi, general)."""
    c = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * w
    if math.pi - th < 1e-4:
        k = 0
        for j in range(1, 3):
            if R[j, j] > R[k, k]:
                k = j
        axis = 0.5 * R[:, k].copy()
        axis[k] += 0.5
        axis /= math.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
        if axis[0] * w[0] + axis[1] * w[1] + axis[2] * w[2] < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * math.sin(th)) * w


@kernel
def skew_times(t, R):
    """[t]x R."""
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return matmul(tx, R)


@kernel
def frame(R, t):
    """(U, V), U = [b1, t x b1, t] right-handed, V = R^T U (geometry.canonical.frame)."""
    x, y, z = t[0], t[1], t[2]
    if abs(x) < 0.9:
        b0, b1, b2 = 0.0, z, -y
    else:
        b0, b1, b2 = -z, 0.0, x
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    b0, b1, b2 = b0 / nb, b1 / nb, b2 / nb
    U = np.empty((3, 3))
    U[0, 0], U[1, 0], U[2, 0] = b0, b1, b2
    U[0, 1], U[1, 1], U[2, 1] = y * b2 - z * b1, z * b0 - x * b2, x * b1 - y * b0
    U[0, 2], U[1, 2], U[2, 2] = x, y, z
    return U, matmul_tn(R, U)


@kernel
def kron_vu(U, V):
    """K = V (x) U (9x9): vec(U E V^T) = K vec(E), column-major vec."""
    K = np.empty((9, 9))
    for c in range(3):
        for r in range(3):
            for c2 in range(3):
                for r2 in range(3):
                    K[3 * c + r, 3 * c2 + r2] = V[c, c2] * U[r, r2]
    return K


@kernel
def congruence(C, K):
    """K^T C K for C (n, n), K (n, m), with explicit loops (no BLAS call overhead at 9x9)."""
    n, m = K.shape
    T = np.zeros((n, m))
    for p in range(n):
        for q in range(n):
            c = C[p, q]
            for b in range(m):
                T[p, b] += c * K[q, b]
    out = np.zeros((m, m))
    for p in range(n):
        for a in range(m):
            k = K[p, a]
            for b in range(m):
                out[a, b] += k * T[p, b]
    return out


@kernel
def cholesky(A):
    """(L, ok): lower Cholesky factor of the symmetric A (lower triangle read); ok is False when a
    pivot is not positive (A not positive definite), as LAPACK potrf decides."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / d
    return L, True


@kernel
def cholesky_solve(L, b):
    """x with L L^T x = b (b a vector)."""
    n = L.shape[0]
    x = b.copy()
    for i in range(n):
        v = x[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]
    return x


@kernel
def spd_solve(A, b):
    """(A^-1 b, ok) by Cholesky; ok False (and x zero) when A is not positive definite."""
    L, ok = cholesky(A)
    if not ok:
        return np.zeros(b.shape[0]), False
    return cholesky_solve(L, b), True


@kernel
def spd_inverse(A):
    """(A^-1, ok) by Cholesky; ok False when A is not positive definite."""
    n = A.shape[0]
    L, ok = cholesky(A)
    X = np.zeros((n, n))
    if not ok:
        return X, False
    e = np.zeros(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        X[:, j] = cholesky_solve(L, e)
    return X, True


@kernel
def trace_scale(C):
    """1 / trace(C) (1 below 1e-300) for a 9x9 C, the diagonal summed in numpy's order (pairwise:
    eight partial sums, combined as a tree, then the ninth), so the scaled data matrix is bit for
    bit linalg.trace_scale's."""
    d = np.empty(9)
    for i in range(9):
        d[i] = C[i, i]
    tr = ((d[0] + d[1]) + (d[2] + d[3])) + ((d[4] + d[5]) + (d[6] + d[7])) + d[8]
    return 1.0 / tr if tr > 1e-300 else 1.0
