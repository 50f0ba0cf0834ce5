"""Closed-form-plus-tiny-eigenvalue-problem dual certificate for a local solution.

Given a candidate (R, t) and the 16-variable form of essential_form.py, a valid lower bound is
rho + 5 min(0, lambda_min(S)) for ANY (rho, lam), S = Q0 - rho E_hh + sum_k lam_k A_k.
1. Stationarity (closed form): at a tight optimum the three lifted directions v_h = (1,0,0,0),
   v_e = (0,e,0,0), v_tq = (0,0,t,q) (spanning the 4 symmetric solutions, seed eq. 21) lie in the
   null space of S; this is linear in (rho, lam): a least-squares solve leaves an affine family
   lam = lam0 + N mu (mu has ~14 dimensions).
2. The remaining freedom is spent on making S positive on the 13-dimensional complement of the null
   directions: a phase-I barrier Newton method on max s s.t. W^T S(mu) W - s I PSD, stopped as soon
   as s > 0 (strictly positive: certified up to rounding) or after max_iter steps (not certified).
Both steps run in the canonical frame of canonical.py, where the candidate is (I, e3): the null
directions, the stationarity pseudo-inverse, its null space, the complement W and the directions of
step 2 are constants computed once; per solve only C' = K^T C_E K enters, linearly. The multipliers
are mapped back to the data's frame (the constraint span is invariant under the congruence) and the
bound is recomputed there from (rho, lam) alone, as verify_certificate does. The per-solve part is
compiled (relpose_ros.compiled.dual); the constants are computed here once.
Everything is independent of N; numbers are computed on the scaled objective (trace(C_E) = 1).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from relpose_ros.certificate import bound
from relpose_ros.certificate.certificate import NULL_TOL
from relpose_ros.certificate.essential16 import form as ef
from relpose_ros.compiled import dual as compiled_dual
from relpose_ros.geometry.canonical import E0


MAX_NEWTON_STEPS = 60  # phase-I steps before giving up (a failed start: not certified)


class FastCertificate(NamedTuple):
    rho: float
    lam: np.ndarray
    min_eigenvalue: float
    lower_bound: float
    newton_iterations: int
    null_dim: int  # eigenvalues of S within NULL_TOL of the largest




def _null_directions(z: np.ndarray) -> np.ndarray:
    V = np.zeros((ef.N_E, 3))
    V[0, 0] = 1.0
    V[1:10, 1] = z[1:10]
    V[10:, 2] = z[10:]
    return V


def _complement(V: np.ndarray) -> np.ndarray:
    Qv, _ = np.linalg.qr(V, mode="complete")
    return Qv[:, V.shape[1]:]


@dataclass(frozen=True)
class _Canonical:
    """The data-independent part of steps 1-2 at the canonical point (I, e3)."""

    P: np.ndarray  # (30, 9): least-squares stationarity solution x0 = P y, y = C' e0
    N: np.ndarray  # (30, d): null space of the stationarity equations
    W_E: np.ndarray  # (9, 13): rows 1:10 of the orthonormal complement W of the null directions
    A0_lin: np.ndarray  # (169, 9): vec(W^T sum_k x0_k ops_k W) = A0_lin y
    dirs: np.ndarray  # (m, 13, 13): orthonormal directions of W^T (sum_k (N mu)_k ops_k) W
    B: np.ndarray  # (m, d): mu = B^T nu for unit directions nu
    coef: np.ndarray  # (29, 256): lam = coef vec(M) for M in the span of the constraints
    nu_iso: np.ndarray  # (m,): step-2 maximizer for isotropic data, per unit of its lambda_2(C')


@lru_cache(maxsize=1)
def _canonical() -> _Canonical:
    A = ef.constraints()
    E00 = np.zeros((ef.N_E, ef.N_E))
    E00[0, 0] = 1.0
    ops = np.concatenate([A, -E00[None]])  # unknowns x = (lam, rho)
    V = _null_directions(np.concatenate([[1.0], E0, [0, 0, 1.0, 0, 0, 1.0]]))
    J = np.einsum("kij,jv->vik", ops, V).reshape(-1, ops.shape[0])  # S V = 0, row (v, i)
    U, sv, Vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(sv > sv[0] * 1e-10))
    Jpinv = Vt[:rank].T @ (U[:, :rank].T / sv[:rank, None])
    # S V = 0 with S = Q0' + sum x_k ops_k: Q0' V vanishes except column 1, rows 1:10 (= C' e0)
    P = -Jpinv[:, ef.N_E + 1:ef.N_E + 10]
    N = Vt[rank:].T
    W = _complement(V)
    m = W.shape[1]
    opsW = np.einsum("ia,kij,jb->abk", W, ops, W).reshape(m * m, -1)
    As = np.einsum("ia,kij,jb->kab", W, np.tensordot(N.T, ops, 1), W)
    Us, ss, Vts = np.linalg.svd(As.reshape(As.shape[0], -1), full_matrices=False)
    keep = ss > ss[0] * 1e-9  # drops multipliers that do not move S
    coef = _sparsified(np.linalg.pinv(A.reshape(A.shape[0], -1).T))
    dirs = _sparsified(Vts[keep].reshape(-1, m, m))
    P, A0_lin = _sparsified(P), _sparsified(opsW @ P)
    # warm start: isotropic data C' = (I - e0 e0^T / |e0|^2) / 8 (lambda_2 = 1/8); on the seed's
    # configurations the step-2 solutions point along it with a length ~lambda_2(C')
    # (experiments/fast_certificate.py): it saves most Newton steps
    Ciso = (np.eye(9) - np.outer(E0, E0) / (E0 @ E0)) / 8.0
    A0 = W[1:10].T @ Ciso @ W[1:10] + (A0_lin @ (Ciso @ E0)).reshape(m, m)
    nu_iso, _ = _phase1(0.5 * (A0 + A0.T), dirs, 200, -1.0)  # maximizes lambda_min (unreachable target)
    parts = (P, N, W[1:10], A0_lin, dirs, (Us[:, keep] / ss[keep]).T, coef, 8.0 * nu_iso)
    return _Canonical(*(np.ascontiguousarray(a) for a in parts))  # the kernels' layout


def _sparsified(M: np.ndarray) -> np.ndarray:
    """M with the rounding of its exact zeros (below 1e-12 of its largest entry) set to zero: the
    kernels then skip them (compiled.dense's sparse products). These constants have no entries
    between 1e-12 and 1e-3 of their largest."""
    M = M.copy()
    M[np.abs(M) < 1e-12 * np.abs(M).max()] = 0.0
    return M


def _phase1(A0: np.ndarray, As: np.ndarray, max_iter: int, target: float,
            mu0: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """mu maximizing lambda_min(A0 + sum mu_j As[j]) until it exceeds -target: damped Newton
    (step 1/(1 + decrement), which stays strictly feasible for this self-concordant barrier) on
    max tau*s + logdet(A(mu) - s I), with tau multiplied by 8 whenever the decrement is small.
    Starts from mu0 (a warm start) when that is better than mu = 0. Stops at the best point so far
    when the barrier matrix stops being numerically positive definite (compiled.dual.phase1)."""
    warm = mu0 is not None
    mu0 = np.zeros(As.shape[0]) if mu0 is None else mu0
    As = np.ascontiguousarray(As)
    mu, it, _ = compiled_dual.phase1(np.ascontiguousarray(A0), As, *_nonzeros(As), int(max_iter), float(target),
                                     np.ascontiguousarray(mu0, dtype=float), warm)
    return mu, it


def certify_local(CE_scaled: np.ndarray, R: np.ndarray, t: np.ndarray, target: float = 0.0,
                  max_iter: int = MAX_NEWTON_STEPS, lam2: float | None = None) -> FastCertificate:
    """Dual certificate for (R, t) on the scaled essential-form objective (see module doc). lam2:
    lambda_2 of CE_scaled (the warm start's scale; computed when None)."""
    rho, lam, ev, iters = compiled_dual.certify(
        np.ascontiguousarray(CE_scaled, dtype=float), np.ascontiguousarray(R, dtype=float),
        np.ascontiguousarray(t, dtype=float), float(target), int(max_iter),
        float("nan") if lam2 is None else float(lam2), *kernel_constants())
    return fast_certificate(rho, lam, ev, iters)


def fast_certificate(rho: float, lam: np.ndarray, ev: np.ndarray, iters: int) -> FastCertificate:
    """The bound and null dimension of multipliers (rho, lam) with eigenvalues ev of S (ascending)."""
    evl = ev.tolist()  # 16 Python floats
    lb = bound.lower_bound(rho, evl, ef.NORM_SQ)
    cap = NULL_TOL * evl[-1]
    return FastCertificate(rho, lam, evl[0], lb, iters, sum(map(cap.__ge__, evl)))  # e <= cap


def _nonzeros(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((row, flat column) int pairs, values) of the entries of M (rows, ...) that are not zero."""
    Mf = M.reshape(M.shape[0], -1)
    r, c = np.nonzero(Mf)
    return np.ascontiguousarray(np.stack([r, c], axis=1).astype(np.int64)), np.ascontiguousarray(Mf[r, c])


@lru_cache(maxsize=1)
def kernel_constants() -> tuple:
    """The canonical-frame constants in compiled.dual.certify's argument order (after lam2); the
    sparse ones (P, W_E, A0_lin, the directions, the constraints, the coefficient map) as their
    nonzeros, the directions also dense (the Newton steps' matrix products)."""
    k = _canonical()
    return (E0, *_nonzeros(k.P), k.N, *_nonzeros(k.W_E), *_nonzeros(k.A0_lin), k.dirs, *_nonzeros(k.dirs), k.B,
            k.nu_iso, *_nonzeros(ef.constraints()), *_nonzeros(k.coef))
