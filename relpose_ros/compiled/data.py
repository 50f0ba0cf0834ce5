"""The O(N) passes over the pairs: validation and unit rows, the 9x9 essential data matrix C_E, the
Kabsch cross-covariance, the epipolar cost."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.pairs import epipolar_residual, rotate, unit_row

# validation verdicts of validated_pairs
OK, NON_FINITE, ZERO_ROW, BAD_WEIGHTS, WEIGHTS_OUT_OF_RANGE = 0, 1, 2, 3, 4
PAIR = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])  # index of the symmetric product x_j x_k


@kernel
def essential_data_matrix(f1, f2, w):
    """C_E = sum_i w_i a_i a_i^T, a_i = f2_i (x) f1_i (a_i[3j + k] = f2_ij f1_ik), so
    f1^T E f2 = a_i . vec(E) (column-major vec). Its entries C[3j + a, 3k + b] =
    sum w f2_j f2_k f1_a f1_b take 36 distinct values, the moments M[jk, ab] of the symmetric
    products (jk, ab over the 6 index pairs): only those are accumulated, exactly symmetric."""
    M = np.zeros((6, 6))
    p1, p2 = np.empty(6), np.empty(6)
    for i in range(f1.shape[0]):
        a0, a1, a2 = f1[i, 0], f1[i, 1], f1[i, 2]
        b0, b1, b2 = f2[i, 0], f2[i, 1], f2[i, 2]
        wi = w[i]
        p1[0], p1[1], p1[2], p1[3], p1[4], p1[5] = a0 * a0, a0 * a1, a0 * a2, a1 * a1, a1 * a2, a2 * a2
        wb0, wb1, wb2 = wi * b0, wi * b1, wi * b2
        p2[0], p2[1], p2[2], p2[3], p2[4], p2[5] = wb0 * b0, wb0 * b1, wb0 * b2, wb1 * b1, wb1 * b2, wb2 * b2
        for u in range(6):
            pu = p2[u]
            for v in range(6):
                M[u, v] += pu * p1[v]
    C = np.empty((9, 9))
    for j in range(3):
        for k in range(3):
            for a in range(3):
                for b in range(3):
                    C[3 * j + a, 3 * k + b] = M[PAIR[j, k], PAIR[a, b]]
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
def validated_pairs(f1, f2, w, w_lo, w_hi):
    """(u1, u2, status, n_eff, w_min, w_max): the unit rows of both bearing sets (pairs.unit_row)
    and the one definition of the validation rules, in this order: a non-finite bearing entry
    (NON_FINITE), a bearing of norm < 1e-12 (ZERO_ROW), a negative or non-finite weight
    (BAD_WEIGHTS), a positive weight outside [w_lo, w_hi] (WEIGHTS_OUT_OF_RANGE); n_eff and the
    range refer to the positive weights. problem.raise_if_invalid words the verdicts."""
    n = f1.shape[0]
    u1, u2 = np.empty((n, 3)), np.empty((n, 3))
    zero, bad, n_eff, wmin, wmax = False, False, 0, np.inf, -np.inf
    for i in range(n):
        s1, s2 = unit_row(f1, i, u1), unit_row(f2, i, u2)
        if s1 == 1 or s2 == 1:
            return u1, u2, NON_FINITE, 0, wmin, wmax
        zero = zero or s1 == 2 or s2 == 2
        wi = w[i]
        if not (np.isfinite(wi) and wi >= 0.0):
            bad = True
        elif wi > 0.0:
            n_eff += 1
            wmin, wmax = min(wmin, wi), max(wmax, wi)
    if zero or bad:
        return u1, u2, ZERO_ROW if zero else BAD_WEIGHTS, n_eff, wmin, wmax
    if n_eff > 0 and (wmin < w_lo or wmax > w_hi):
        return u1, u2, WEIGHTS_OUT_OF_RANGE, n_eff, wmin, wmax
    return u1, u2, OK, n_eff, wmin, wmax


@kernel
def epipolar_cost(f1, f2, w, R, t):
    """sum_i w_i (t . (f1_i x R f2_i))^2 (seed eq. 3), from the bearings."""
    s = 0.0
    for i in range(f1.shape[0]):
        g0, g1, g2 = rotate(R, f2, i)
        r = epipolar_residual(f1, i, g0, g1, g2, t)
        s += w[i] * r * r
    return s
