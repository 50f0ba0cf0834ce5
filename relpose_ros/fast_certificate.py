"""Closed-form-plus-tiny-eigenvalue-problem dual certificate for a local solution (issue 5).

Given a candidate (R, t) and the 16-variable form of essential_form.py, a valid lower bound is
rho + 5 min(0, lambda_min(S)) for ANY (rho, lam), S = Q0 - rho E_hh + sum_k lam_k A_k (GUIDE §3).
1. Stationarity (closed form): at a tight optimum the three lifted directions v_h = (1,0,0,0),
   v_e = (0,e,0,0), v_tq = (0,0,t,q) (spanning the 4 symmetric solutions, seed eq. 21) lie in the
   null space of S; this is linear in (rho, lam): a least-squares solve leaves an affine family
   lam = lam0 + N mu (mu has ~14 dimensions).
2. The remaining freedom is spent on making S positive on the 13-dimensional complement of the null
   directions: a phase-I barrier Newton method on max s s.t. W^T S(mu) W - s I PSD, stopped as soon
   as s > 0 (strictly positive: certified up to rounding) or after max_iter steps (not certified).
Everything is independent of N; numbers are computed on the scaled objective (trace(C_E) = 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import essential_form as ef


@dataclass(frozen=True)
class FastCertificate:
    rho: float
    lam: np.ndarray
    min_eigenvalue: float
    lower_bound: float
    newton_iterations: int


def _null_directions(z: np.ndarray) -> np.ndarray:
    V = np.zeros((ef.N_E, 3))
    V[0, 0] = 1.0
    V[1:10, 1] = z[1:10]
    V[10:, 2] = z[10:]
    return V


def _stationarity(Q0: np.ndarray, V: np.ndarray):
    """(x0, N): all (lam, rho) with S V = 0 are x0 + N mu (least squares + null space)."""
    A = ef.constraints()
    E00 = np.zeros((ef.N_E, ef.N_E))
    E00[0, 0] = 1.0
    ops = np.concatenate([A, -E00[None]])  # unknowns x = (lam, rho)
    J = np.einsum("kij,jv->vik", ops, V).reshape(-1, ops.shape[0])
    b = -(Q0 @ V).T.reshape(-1)
    U, sv, Vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(sv > sv[0] * 1e-10))
    x0 = Vt[:rank].T @ ((U[:, :rank].T @ b) / sv[:rank])
    return x0, Vt[rank:].T, ops


def _complement(V: np.ndarray) -> np.ndarray:
    Qv, _ = np.linalg.qr(V, mode="complete")
    return Qv[:, V.shape[1]:]


def _phase1(A0: np.ndarray, As: np.ndarray, max_iter: int, target: float) -> tuple[np.ndarray, int]:
    """mu maximizing lambda_min(A0 + sum mu_j As[j]) until it exceeds -target: damped Newton
    (step 1/(1 + decrement), which stays strictly feasible for this self-concordant barrier) on
    max tau*s + logdet(A(mu) - s I), with tau multiplied by 8 whenever the decrement is small."""
    n, d = A0.shape[0], As.shape[0]
    Af = As.reshape(d, n * n)
    mu = np.zeros(d)
    best, best_l = mu, np.linalg.eigvalsh(A0)[0]
    if best_l > -target:
        return mu, 0
    gap = max(abs(best_l), abs(target), 1e-300)
    s = best_l - gap  # strictly below lambda_min, on its own scale
    tau = 1.0 / gap
    idx = np.arange(n)
    for it in range(1, max_iter + 1):
        A = A0 + (mu @ Af).reshape(n, n)
        X = A.copy()
        X[idx, idx] -= s
        Xi = np.linalg.inv(X)
        G = (Xi @ As).reshape(d, n * n)  # Xi A_j, flattened
        grad = np.empty(d + 1)
        grad[:d] = G[:, :: n + 1].sum(axis=1)
        grad[d] = tau - np.trace(Xi)
        Gt = (As @ Xi).reshape(d, n * n)  # A_k Xi = (Xi A_k)^T, so G_j . Gt_k = tr(Xi A_j Xi A_k)
        H = np.empty((d + 1, d + 1))
        H[:d, :d] = G @ Gt.T
        Xi2 = (Xi @ Xi).reshape(-1)
        H[:d, d] = H[d, :d] = -(Af @ Xi2)
        H[d, d] = Xi2[:: n + 1].sum()
        step = np.linalg.solve(H + 1e-12 * np.trace(H) / (d + 1) * np.eye(d + 1), grad)
        dec = float(np.sqrt(max(grad @ step, 0.0)))
        alpha = 1.0 / (1.0 + dec)
        mu, s = mu + alpha * step[:d], s + alpha * step[d]
        lmin = np.linalg.eigvalsh(A0 + (mu @ Af).reshape(n, n))[0]
        if lmin > best_l:
            best, best_l = mu, lmin
        if best_l > -target:
            return best, it
        if dec < 0.5:
            tau *= 8.0
    return best, max_iter


def certify_local(CE_scaled: np.ndarray, R: np.ndarray, t: np.ndarray, target: float = 0.0,
                  max_iter: int = 60) -> FastCertificate:
    """Dual certificate for (R, t) on the scaled essential-form objective (see module doc)."""
    Q0 = ef.objective(CE_scaled)
    z = ef.lift(R, t)
    V = _null_directions(z)
    x0, N, ops = _stationarity(Q0, V)
    W = _complement(V)
    S0 = Q0 + np.tensordot(x0, ops, 1)
    A0 = W.T @ S0 @ W
    As = W.T @ np.tensordot(N.T, ops, 1) @ W
    # orthonormal, independent directions of the family (drops multipliers that do not move S)
    U, sv, Vt = np.linalg.svd(As.reshape(As.shape[0], -1), full_matrices=False)
    keep = sv > sv[0] * 1e-9
    B = (U[:, keep] / sv[keep]).T  # mu = B^T nu maps unit directions nu
    try:
        mu_n, iters = _phase1(0.5 * (A0 + A0.T), Vt[keep].reshape(-1, *A0.shape), max_iter, target)
    except np.linalg.LinAlgError:  # numerically singular barrier: keep the stationarity solution
        mu_n, iters = np.zeros(int(keep.sum())), -1
    x = x0 + N @ (B.T @ mu_n)
    lam, rho = x[:-1], x[-1]
    lb, lmin = bound(Q0, rho, lam)
    return FastCertificate(rho, lam, lmin, lb, iters)


def bound(Q0: np.ndarray, rho: float, lam: np.ndarray) -> tuple[float, float]:
    """(rho + 5 min(0, lambda_min(S)) minus a rounding margin, lambda_min(S)) for the 16-var form."""
    S = Q0 + np.tensordot(lam, ef.constraints(), 1)
    S[0, 0] -= rho
    ev = np.linalg.eigvalsh(0.5 * (S + S.T))
    margin = S.shape[0] * np.finfo(float).eps * max(abs(ev[0]), abs(ev[-1]))
    return float(rho + ef.NORM_SQ * (min(0.0, ev[0]) - margin)), float(ev[0])
