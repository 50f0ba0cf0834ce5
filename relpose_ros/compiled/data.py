"""The O(N) pass over the pairs: the 9x9 essential data matrix C_E."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.jit import kernel


@kernel
def essential_data_matrix(f1, f2, w):
    """C_E = sum_i w_i a_i a_i^T, a_i = f2_i (x) f1_i (a_i[3j + k] = f2_ij f1_ik), so
    f1^T E f2 = a_i . vec(E) (column-major vec); upper triangle accumulated, then mirrored."""
    C = np.zeros((9, 9))
    a = np.empty(9)
    for n in range(f1.shape[0]):
        for j in range(3):
            for k in range(3):
                a[3 * j + k] = f2[n, j] * f1[n, k]
        wn = w[n]
        for p in range(9):
            wp = wn * a[p]
            for q in range(p, 9):
                C[p, q] += wp * a[q]
    for p in range(9):
        for q in range(p):
            C[p, q] = C[q, p]
    return C


@kernel
def unit_rows(f):
    """(f / |f| row-wise, status): status 0 ok, 1 a non-finite entry, 2 a row of norm < 1e-12. Each
    row is first divided by its largest |component| (norms of ~1e154 and above would overflow)."""
    n = f.shape[0]
    out = np.empty((n, 3))
    status = 0
    for i in range(n):
        a, b, c = f[i, 0], f[i, 1], f[i, 2]
        if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
            return out, 1
        s = max(abs(a), abs(b), abs(c))
        if s == 0.0:
            status = 2
            continue
        a, b, c = a / s, b / s, c / s
        r = np.sqrt(a * a + b * b + c * c)
        if r * s < 1e-12:
            status = 2
            continue
        out[i, 0], out[i, 1], out[i, 2] = a / r, b / r, c / r
    return out, status


@kernel
def epipolar_cost(f1, f2, w, R, t):
    """sum_i w_i (t . (f1_i x R f2_i))^2 (seed eq. 3), from the bearings."""
    s = 0.0
    for i in range(f1.shape[0]):
        g0 = R[0, 0] * f2[i, 0] + R[0, 1] * f2[i, 1] + R[0, 2] * f2[i, 2]
        g1 = R[1, 0] * f2[i, 0] + R[1, 1] * f2[i, 1] + R[1, 2] * f2[i, 2]
        g2 = R[2, 0] * f2[i, 0] + R[2, 1] * f2[i, 1] + R[2, 2] * f2[i, 2]
        r = (t[0] * (f1[i, 1] * g2 - f1[i, 2] * g1) + t[1] * (f1[i, 2] * g0 - f1[i, 0] * g2)
             + t[2] * (f1[i, 0] * g1 - f1[i, 1] * g0))
        s += w[i] * r * r
    return s
