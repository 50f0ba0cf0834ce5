"""Per-solve geometry: the linear start from C_E and the cheirality counts."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.dense import det3, matmul
from relpose_ros.compiled.eigen import eigh_small
from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.pairs import cheirality_sign, rotate


@kernel
def linear_start(CE, W):
    """(R, t): the first Hartley-Zisserman decomposition (U W V^T, U e3) of the smallest
    eigenvector of C_E unvec'd column-major (local.linear.linear_start); W the 90-degree rotation."""
    R, t, _ = linear_start_and_spectrum(CE, W)
    return R, t


@kernel
def data_spectrum(CE):
    """The eigenvalues of C_E (ascending) as linear_start_and_spectrum computes them."""
    return eigh_small(CE)[0]


@kernel
def linear_start_and_spectrum(CE, W):
    """(R, t, eigenvalues of C_E ascending): linear_start and the spectrum of its eigh. The SVD is
    LAPACK's: which of the 4 decompositions comes first (the LM's start) follows its signs."""
    ev, V = eigh_small(CE)
    E = np.empty((3, 3))
    for c in range(3):
        for r in range(3):
            E[r, c] = V[3 * c + r, 0]
    U, _, Vt = np.linalg.svd(E)
    if det3(U) < 0:
        U = -U
    if det3(Vt) < 0:
        Vt = -Vt
    return matmul(matmul(U, W), Vt), U[:, 2].copy(), ev


@kernel
def cheirality_counts(f1, f2, R, t):
    """Pairs in front of both cameras for (R, t) and for (R, -t) (geometry.cheirality): midpoint
    depths d1 f1 ~= R (d2 f2) + t from the 2x2 normal equations, both positive / both negative
    (pairs.cheirality_sign; parallel rays are counted nowhere)."""
    n_pos = 0
    n_neg = 0
    for i in range(f1.shape[0]):
        g0, g1, g2 = rotate(R, f2, i)
        sg = cheirality_sign(f1, i, g0, g1, g2, t)
        if sg > 0:
            n_pos += 1
        elif sg < 0:
            n_neg += 1
    return n_pos, n_neg
