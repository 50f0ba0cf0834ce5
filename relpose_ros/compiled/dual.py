"""The dual certificate of the 16-variable essential form (certificate.essential16.dual documents
the method): stationarity in closed form, the phase-I barrier Newton on the 13x13 complement, and
the eigenvalues of S(rho, lam) in the data's frame."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import (cholesky, congruence, frame, kron_vu, matvec, sparse_congruence,
                                        sparse_matvec, sparse_vecmat, spd_inverse, spd_solve, vecmat)
from relpose_ros.compiled.jit import kernel


@kernel
def _combined(A0, Af_ij, Af_v, mu):
    """A0 + sum_j mu_j A_j (the A_j as the nonzeros of their rows vec(A_j)); a copy of A0 when mu
    is zero (the same numbers, without the sum)."""
    n = A0.shape[0]
    for j in range(mu.shape[0]):
        if mu[j] != 0.0:
            return A0 + sparse_vecmat(mu, Af_ij, Af_v, n * n).reshape(n, n)
    return A0.copy()


@kernel
def _lmin(A0, Af_ij, Af_v, mu):
    return np.linalg.eigvalsh(_combined(A0, Af_ij, Af_v, mu))[0]


@kernel
def _above(A0, Af_ij, Af_v, mu, m):
    """lambda_min(A0 + sum mu_j A_j) > m, decided by a Cholesky factorization of the shifted
    matrix (only the sign is needed here; the bound is computed from S's eigenvalues)."""
    n = A0.shape[0]
    A = _combined(A0, Af_ij, Af_v, mu)
    for i in range(n):
        A[i, i] -= m
    return cholesky(A)[1]


@kernel
def phase1(A0, As, As_ij, As_v, max_iter, target, mu0, warm):
    """(mu, iterations, ok): mu maximizing lambda_min(A0 + sum mu_j As[j]) until it exceeds
    -target, by damped Newton on max tau s + logdet(A(mu) - s I) (tau x8 when the decrement is
    small); starts from mu0 when warm and that is better than mu = 0. ok is False when the barrier
    left its domain (numerically singular). (As_ij, As_v): the nonzeros of As as (d, n * n)."""
    n, d = A0.shape[0], As.shape[0]
    Af = np.ascontiguousarray(As).reshape(d, n * n)
    mu = np.zeros(d)
    if _above(A0, As_ij, As_v, mu, -target):  # the usual exits: mu = 0 or the warm start certifies
        return mu, 0, True
    if warm and _above(A0, As_ij, As_v, mu0, -target):
        return mu0.copy(), 0, True
    best, best_l = mu, _lmin(A0, As_ij, As_v, mu)
    if warm and best_l <= -target:
        l0 = _lmin(A0, As_ij, As_v, mu0)
        if l0 > best_l:
            mu, best, best_l = mu0.copy(), mu0.copy(), l0
    if best_l > -target:
        return mu, 0, True
    gap = max(abs(best_l), abs(target), 1e-300)
    s = best_l - gap  # strictly below lambda_min, on its own scale
    tau = 1.0 / gap
    G = np.empty((d, n, n))
    Gt = np.empty((d, n, n))
    grad = np.empty(d + 1)
    H = np.empty((d + 1, d + 1))
    for it in range(1, max_iter + 1):
        X = A0 + (mu @ Af).reshape(n, n)
        for i in range(n):
            X[i, i] -= s
        Xi, ok = spd_inverse(X)  # X is positive definite inside the barrier
        if not ok:
            return best, it, False
        for j in range(d):
            G[j] = Xi @ As[j]
            Gt[j] = As[j] @ Xi  # (Xi A_j)^T, so G_j . Gt_k = tr(Xi A_j Xi A_k)
            grad[j] = np.trace(G[j])
        grad[d] = tau - np.trace(Xi)
        Gf = G.reshape(d, n * n)
        H[:d, :d] = Gf @ Gt.reshape(d, n * n).T
        Xi2 = Xi @ Xi
        col = -(Af @ Xi2.reshape(n * n))
        H[:d, d] = col
        H[d, :d] = col
        H[d, d] = np.trace(Xi2)
        reg = 1e-12 * np.trace(H) / (d + 1)
        for i in range(d + 1):
            H[i, i] += reg
        step, ok = spd_solve(H, grad)
        if not ok:
            step = np.linalg.lstsq(H, grad, rcond=(d + 1) * 2.220446049250313e-16)[0]
        dec = math.sqrt(max(grad @ step, 0.0))
        alpha = 1.0 / (1.0 + dec)
        mu = mu + alpha * step[:d]
        s = s + alpha * step[d]
        if _above(A0, As_ij, As_v, mu, -target):
            return mu, it, True
        lmin = _lmin(A0, As_ij, As_v, mu)
        if lmin > best_l:
            best, best_l = mu, lmin
        if best_l > -target:
            return best, it, True
        if dec < 0.5:
            tau *= 8.0
    return best, max_iter, True


BLOCKS = (0, 1, 10, 13, 16)  # z = [h, vec(E), t, q]


@kernel
def _lift_back(Mc, U, V):
    """G Mc G^T for G = blkdiag(1, V (x) U, U, V) acting on z = [h, vec(E), t, q] (the
    canonical frame's multiplier matrix in the data's frame), block by block."""
    G = np.zeros((16, 16))
    G[0, 0] = 1.0
    G[1:10, 1:10] = kron_vu(U, V)
    G[10:13, 10:13] = U
    G[13:16, 13:16] = V
    T = np.zeros((16, 16))
    for b in range(4):  # T = G Mc: rows of block b mix only among themselves
        lo, hi = BLOCKS[b], BLOCKS[b + 1]
        for i in range(lo, hi):
            for k in range(lo, hi):
                g = G[i, k]
                for j in range(16):
                    T[i, j] += g * Mc[k, j]
    M = np.zeros((16, 16))
    for b in range(4):  # M = T G^T
        lo, hi = BLOCKS[b], BLOCKS[b + 1]
        for i in range(16):
            for j in range(lo, hi):
                acc = 0.0
                for k in range(lo, hi):
                    acc += T[i, k] * G[j, k]
                M[i, j] = acc
    return M


@kernel
def _combine(x, ij, v):
    """sum_k x_k A_k (16x16) from the constraints' nonzeros A_k[f] = v at (k, f) = ij rows."""
    out = np.zeros(256)
    for r in range(v.shape[0]):
        out[ij[r, 1]] += x[ij[r, 0]] * v[r]
    return out.reshape(16, 16)


@kernel
def certify(CEs, R, t, target, max_iter, lam2, E0, P_ij, P_v, N, W_ij, W_v, A0_ij, A0_v, dirs, dirs_ij, dirs_v,
            B, nu_iso, A_ij, A_v, coef_ij, coef_v):
    """(rho, lam, eigenvalues of S ascending, Newton iterations) of
    certificate.essential16.dual.certify_local; the constants are its _Canonical ones, the sparse
    ones (P, W_E, A0_lin, dirs as (d, 169)) as their nonzeros (dense.nonzeros), (A_ij, A_v) the
    nonzeros of the 29 constraints, (coef_ij, coef_v) those of the map vec(M) -> lam.
    lam2: lambda_2 of CEs (the warm start's scale), computed here when NaN."""
    U, V = frame(R, t)
    Cc = congruence(CEs, kron_vu(U, V))
    y = matvec(Cc, E0)
    m = dirs.shape[1]
    A0 = sparse_congruence(Cc, W_ij, W_v, m) + sparse_matvec(A0_ij, A0_v, y, m * m).reshape(m, m)
    if np.isnan(lam2):
        lam2 = np.linalg.eigvalsh(Cc)[1]
    nu, iters, ok = phase1(0.5 * (A0 + A0.T), dirs, dirs_ij, dirs_v, max_iter, target, lam2 * nu_iso, True)
    if not ok:  # numerically singular barrier: keep the stationarity solution
        nu, iters = np.zeros(dirs.shape[0]), -1
    k = N.shape[0] - 1
    x = sparse_matvec(P_ij, P_v, y, k + 1) + matvec(N, vecmat(nu, B))
    rho = x[k]
    M = _lift_back(_combine(x, A_ij, A_v), U, V)  # back to the data's frame
    Mf = M.reshape(256)
    lam = np.zeros(k)
    for r in range(coef_v.shape[0]):
        lam[coef_ij[r, 0]] += coef_v[r] * Mf[coef_ij[r, 1]]
    S = _combine(lam, A_ij, A_v)
    S[1:10, 1:10] += CEs
    S[0, 0] -= rho
    ev = np.linalg.eigvalsh(0.5 * (S + S.T))
    return rho, lam, ev, iters
