"""The rotation-only MSAC's inner loop (robust.rotation_model documents the model): one batch of
2-point samples -- each sample's Kabsch rotation, its truncated score on all pairs, the batch's best
and its refit on its consensus -- in one call, so no (samples x pairs) array exists."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import det3, matmul
from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.pairs import rotation_sq


@kernel
def _procrustes(M):
    """Closest rotation to M (3x3) in Frobenius norm: U diag(1, 1, sign det(U V^T)) V^T from
    LAPACK's SVD, as geometry.so3.project_so3 (dense.project_so3 squares M, which loses the second
    singular vector of a sample of two nearly parallel bearings; a zero determinant keeps U)."""
    U, _, Vt = np.linalg.svd(np.ascontiguousarray(M))
    R = matmul(U, Vt)
    if det3(R) < 0.0:
        for i in range(3):
            U[i, 2] = -U[i, 2]
        R = matmul(U, Vt)
    return R


@kernel
def _rotation_d2(f1, f2, R, i):
    """max(2 - 2 f1_i^T R f2_i, 0) = |f1_i - R f2_i|^2 for unit bearings."""
    c = 0.0
    for a in range(3):
        c += f1[i, a] * (R[a, 0] * f2[i, 0] + R[a, 1] * f2[i, 1] + R[a, 2] * f2[i, 2])
    return max(2.0 - 2.0 * c, 0.0)


@kernel
def msac_batch(f1, f2, w, idx, th2, best):
    """(improved, score, mask) of one batch of rotation-only samples idx (b, 2) on unit bearings:
    per sample R = _procrustes(f1_a f2_a^T + f1_b f2_b^T) scored by sum_i min(d_i^2, th2), d_i^2 =
    |f1_i - R f2_i|^2; when the batch's lowest score (the first of equal ones) is below best, the
    rotation is refitted on its consensus d^2 <= th2 (weighted Kabsch, w the pair weights) and the
    result is (True, min(sample score, refit score), the refit's consensus), else (False, best, -)."""
    n = f1.shape[0]
    top, top_R = math.inf, np.eye(3)
    M = np.empty((3, 3))
    for s in range(idx.shape[0]):
        for a in range(3):
            for b in range(3):
                M[a, b] = f1[idx[s, 0], a] * f2[idx[s, 0], b] + f1[idx[s, 1], a] * f2[idx[s, 1], b]
        R = _procrustes(M)
        sc = 0.0
        for i in range(n):
            sc += min(_rotation_d2(f1, f2, R, i), th2)
        if sc < top:
            top, top_R = sc, R
    mask = np.zeros(n, np.bool_)
    if not top < best:
        return False, best, mask
    M[:, :] = 0.0
    for i in range(n):
        if _rotation_d2(f1, f2, top_R, i) <= th2:
            for a in range(3):
                for b in range(3):
                    M[a, b] += w[i] * f1[i, a] * f2[i, b]
    R = _procrustes(M)
    refit = 0.0
    for i in range(n):
        d2 = rotation_sq(f1, f2, i, R)
        refit += min(d2, th2)
        mask[i] = d2 <= th2
    return True, min(top, refit), mask
