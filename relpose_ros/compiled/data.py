"""The O(N) pass over the pairs: the 9x9 essential data matrix C_E."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.pairs import add_data, epipolar_residual, mirror_upper, rotate, unit_row


@kernel
def essential_data_matrix(f1, f2, w):
    """C_E = sum_i w_i a_i a_i^T, a_i = f2_i (x) f1_i (a_i[3j + k] = f2_ij f1_ik), so
    f1^T E f2 = a_i . vec(E) (column-major vec); upper triangle accumulated, then mirrored."""
    C = np.zeros((9, 9))
    a = np.empty(9)
    for n in range(f1.shape[0]):
        add_data(C, a, f1, f2, n, w[n])
    mirror_upper(C)
    return C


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
