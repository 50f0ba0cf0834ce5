"""Per-solve geometry: the linear start from C_E and the cheirality counts."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.dense import det3
from relpose_ros.compiled.jit import kernel


@kernel
def linear_start(CE, W):
    """(R, t): the first Hartley-Zisserman decomposition (U W V^T, U e3) of the smallest
    eigenvector of C_E unvec'd column-major (local.linear.linear_start); W the 90-degree rotation."""
    _, V = np.linalg.eigh(CE)
    E = np.empty((3, 3))
    for c in range(3):
        for r in range(3):
            E[r, c] = V[3 * c + r, 0]
    U, _, Vt = np.linalg.svd(E)
    if det3(U) < 0:
        U = -U
    if det3(Vt) < 0:
        Vt = -Vt
    return U @ W @ Vt, U[:, 2].copy()


@kernel
def cheirality_counts(f1, f2, R, t):
    """Pairs in front of both cameras for (R, t) and for (R, -t) (geometry.cheirality): midpoint
    depths d1 f1 ~= R (d2 f2) + t from the 2x2 normal equations, both positive / both negative."""
    n_pos = 0
    n_neg = 0
    for i in range(f1.shape[0]):
        g0 = R[0, 0] * f2[i, 0] + R[0, 1] * f2[i, 1] + R[0, 2] * f2[i, 2]
        g1 = R[1, 0] * f2[i, 0] + R[1, 1] * f2[i, 1] + R[1, 2] * f2[i, 2]
        g2 = R[2, 0] * f2[i, 0] + R[2, 1] * f2[i, 1] + R[2, 2] * f2[i, 2]
        a = f1[i, 0] * f1[i, 0] + f1[i, 1] * f1[i, 1] + f1[i, 2] * f1[i, 2]
        b = -(f1[i, 0] * g0 + f1[i, 1] * g1 + f1[i, 2] * g2)
        c = g0 * g0 + g1 * g1 + g2 * g2
        p = f1[i, 0] * t[0] + f1[i, 1] * t[1] + f1[i, 2] * t[2]
        q = -(g0 * t[0] + g1 * t[1] + g2 * t[2])
        det = a * c - b * b
        if abs(det) < 1e-15:
            continue  # parallel rays: depth undefined (NaN in the numpy version), counted nowhere
        d1 = (c * p - b * q) / det
        d2 = (a * q - b * p) / det
        if d1 > 0 and d2 > 0:
            n_pos += 1
        elif d1 < 0 and d2 < 0:
            n_neg += 1
    return n_pos, n_neg
