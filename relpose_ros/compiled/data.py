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
