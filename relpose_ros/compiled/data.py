"""The O(N) passes over the pairs: the 9x9 essential data matrix C_E, the Kabsch cross-covariance,
unit rows, the epipolar cost."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.pairs import epipolar_residual, mirror_upper, rotate, unit_row

CHUNK = 512  # pairs per BLAS product: the two (CHUNK, 9) buffers stay in the L2 cache


@kernel
def essential_data_matrix(f1, f2, w):
    """C_E = sum_i w_i a_i a_i^T, a_i = f2_i (x) f1_i (a_i[3j + k] = f2_ij f1_ik), so
    f1^T E f2 = a_i . vec(E) (column-major vec): A_w^T A over chunks of pairs (BLAS; rows w_i a_i
    and a_i), then the upper triangle mirrored (exactly symmetric)."""
    n = f1.shape[0]
    C = np.zeros((9, 9))
    m = min(n, CHUNK)
    A, Aw = np.empty((m, 9)), np.empty((m, 9))
    for lo in range(0, n, CHUNK):
        k = min(CHUNK, n - lo)
        for r in range(k):
            i, wi = lo + r, w[lo + r]
            for j in range(3):
                for c in range(3):
                    v = f2[i, j] * f1[i, c]
                    A[r, 3 * j + c] = v
                    Aw[r, 3 * j + c] = wi * v
        if k == m:
            C += Aw.T @ A
        else:
            C += Aw[:k].T @ A[:k]
    mirror_upper(C)
    return C


@kernel
def cross_covariance(f1, f2, w):
    """Cr = sum_i w_i f1_i f2_i^T (the Kabsch cross-covariance), accumulated in scalars."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(f1.shape[0]):
        a0, a1, a2 = w[i] * f1[i, 0], w[i] * f1[i, 1], w[i] * f1[i, 2]
        b0, b1, b2 = f2[i, 0], f2[i, 1], f2[i, 2]
        c00, c01, c02 = c00 + a0 * b0, c01 + a0 * b1, c02 + a0 * b2
        c10, c11, c12 = c10 + a1 * b0, c11 + a1 * b1, c12 + a1 * b2
        c20, c21, c22 = c20 + a2 * b0, c21 + a2 * b1, c22 + a2 * b2
    return np.array([[c00, c01, c02], [c10, c11, c12], [c20, c21, c22]])


@kernel
def unit_rows(f):
    """(f / |f| row-wise, status): status 0 ok, 1 a non-finite entry, 2 a row of norm < 1e-12
    (pairs.unit_row)."""
    n = f.shape[0]
    out = np.empty((n, 3))
    status = 0
    for i in range(n):
        s = unit_row(f, i, out)
        if s == 1:
            return out, 1
        if s == 2:
            status = 2
    return out, status


@kernel
def epipolar_cost(f1, f2, w, R, t):
    """sum_i w_i (t . (f1_i x R f2_i))^2 (seed eq. 3), from the bearings."""
    s = 0.0
    for i in range(f1.shape[0]):
        g0, g1, g2 = rotate(R, f2, i)
        r = epipolar_residual(f1, i, g0, g1, g2, t)
        s += w[i] * r * r
    return s
