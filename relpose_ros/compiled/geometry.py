"""Per-solve geometry: the linear start from C_E, the cheirality counts and pose offsets on SO(3) x S^2."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import det3, frame, log_so3, matmul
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


@kernel
def uncovered_mahalanobis2(R0, t0, S_inv, R, t, bound):
    """min over the 4 symmetric copies (R, t), (R, -t), (P_t R, t), (P_t R, -t) (seed eq. 21) of
    x^T S_inv x, x the (d theta, d tau) offset of the copy from (R0, t0) (the test oracle pose_offset:
    the left rotation vector of R R0^T, the log map of the unit t at t0 in its tangent basis); -1 as
    soon as one copy lies within bound (covered)."""
    u0 = t0 / math.sqrt(t0[0] * t0[0] + t0[1] * t0[1] + t0[2] * t0[2])
    B = frame(R0, u0)[0]
    u = t / math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    P = 2.0 * np.outer(u, u) - np.eye(3)
    best = np.inf
    x = np.empty(5)
    for Rc in (R, matmul(P, R)):
        x[:3] = log_so3(matmul(Rc, np.ascontiguousarray(R0.T)))
        for sign in (1.0, -1.0):
            v = sign * u
            cs = v[0] * u0[0] + v[1] * u0[1] + v[2] * u0[2]
            d = v - cs * u0
            nu = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            ang = math.atan2(nu, cs)
            if nu > 1e-15:
                d = d / nu * ang
            elif ang < 1.0:
                d = np.zeros(3)
            else:
                d = B[:, 0] * math.pi
            for j in range(2):
                x[3 + j] = B[0, j] * d[0] + B[1, j] * d[1] + B[2, j] * d[2]
            m2 = 0.0
            for a in range(5):
                for b in range(5):
                    m2 += x[a] * S_inv[a, b] * x[b]
            if m2 <= bound:
                return -1.0
            best = min(best, m2)
    return best
