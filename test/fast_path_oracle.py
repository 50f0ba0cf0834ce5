"""The pure-numpy versions of the fast path's compiled kernels (relpose_ros/compiled/), kept as the
test oracle only: test/unit/test_compiled.py compares the package (which runs the kernels) with
these on seeded instances. Each function is the implementation the package ran before the kernels."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros import linalg
from relpose_ros.certificate import bound
from relpose_ros.certificate.essential16 import form as ef
from relpose_ros.certificate.essential16.dual import _canonical
from relpose_ros.geometry import canonical
from relpose_ros.geometry.canonical import E0, J0, T2, frame, to_canonical
from relpose_ros.geometry.essential import essential
from relpose_ros.geometry.residuals import homography_sq, rotation_sq, sampson_angular
from relpose_ros.geometry.so3 import exp_so3, kabsch, project_so3, skew


# ------------------------------------------------------------------ problem.essential_data_matrix
def essential_data_matrix(f1, f2, w):
    A = np.einsum("ni,nj->nij", f2, f1).reshape(-1, 9)
    return (A * w[:, None]).T @ A


# ------------------------------------------------------------------ local.lm.refine_lm_essential
def _tilt(d):
    d0, d1 = d.tolist()
    c = 1.0 / math.sqrt(1.0 + d0 * d0 + d1 * d1)
    a, b = d0 * c, d1 * c
    s = 1.0 / (1.0 + c)
    Rn = np.array([[1.0 - s * a * a, -s * a * b, a], [-s * a * b, 1.0 - s * b * b, b], [-a, -b, c]])
    return np.array([[0.0, c, -b], [-c, 0.0, a], [b, -a, 0.0]]), Rn


def _damped_step(H, g, mu):
    A = H.copy()
    A.flat[::6] += mu * (np.diag(H) + 1e-12)
    x, ok = linalg.spd_solve(A, g)
    return -x, ok


def refine_lm_essential(CE, R, t, max_iter=50, grad_tol=1e-13):
    Cs = CE * linalg.trace_scale(CE)
    U, V = frame(project_so3(R), t / np.linalg.norm(t))
    mu, it = 1e-9, 0
    for it in range(max_iter):
        Cc = to_canonical(Cs, U, V)
        y = Cc @ E0
        f = float(E0 @ y)
        g = J0.T @ y
        if math.sqrt(g @ g) <= grad_tol * max(1.0, math.sqrt(max(f, 0.0))):
            break
        Hgn = J0.T @ Cc @ J0
        Hx = Hgn + (y @ T2).reshape(5, 5)
        while True:
            step, ok = _damped_step(Hx, g, mu)
            if not ok:
                step, ok = _damped_step(Hgn, g, mu)
            Ew = exp_so3(step[:3])
            N, Rn = _tilt(step[3:])
            de = (Ew.T @ N).reshape(-1) - E0
            df = float(2.0 * (de @ y) + de @ Cc @ de)
            if df <= 0.0 or mu > 1e8:
                break
            mu *= 10.0
        if not df <= 0.0:
            break
        U, V = U @ Rn, V @ Ew.T @ Rn
        mu = max(mu / 10.0, 1e-12)
        if -df <= 1e-16 * max(f, 1e-300) and step @ step < 1e-24:
            it += 1
            break
    else:
        it = max_iter
    return U @ V.T, U[:, 2].copy(), it


# ------------------------------------------------------------------ certificate.essential16.dual
def _lmin(A):
    return float(linalg.eigvalsh(A)[0])


def phase1(A0, As, max_iter, target, mu0=None):
    n, d = A0.shape[0], As.shape[0]
    Af = As.reshape(d, n * n)
    mu = np.zeros(d)
    best, best_l = mu, _lmin(A0)
    if mu0 is not None and best_l <= -target:
        l0 = _lmin(A0 + (mu0 @ Af).reshape(n, n))
        if l0 > best_l:
            mu, best, best_l = mu0, mu0, l0
    if best_l > -target:
        return mu, 0
    gap = max(abs(best_l), abs(target), 1e-300)
    s = best_l - gap
    tau = 1.0 / gap
    idx = np.arange(n)
    eye = np.eye(n)
    for it in range(1, max_iter + 1):
        A = A0 + (mu @ Af).reshape(n, n)
        X = A.copy()
        X[idx, idx] -= s
        Xi, ok = linalg.spd_solve(X, eye)
        if not ok:
            raise np.linalg.LinAlgError("barrier left its domain")
        G = (Xi @ As).reshape(d, n * n)
        grad = np.empty(d + 1)
        grad[:d] = G[:, :: n + 1].sum(axis=1)
        grad[d] = tau - np.trace(Xi)
        Gt = (As @ Xi).reshape(d, n * n)
        H = np.empty((d + 1, d + 1))
        H[:d, :d] = G @ Gt.T
        Xi2 = (Xi @ Xi).reshape(-1)
        H[:d, d] = H[d, :d] = -(Af @ Xi2)
        H[d, d] = Xi2[:: n + 1].sum()
        H.flat[:: d + 2] += 1e-12 * np.trace(H) / (d + 1)
        step, ok = linalg.spd_solve(H, grad)
        if not ok:
            step = np.linalg.lstsq(H, grad, rcond=None)[0]
        dec = float(np.sqrt(max(grad @ step, 0.0)))
        alpha = 1.0 / (1.0 + dec)
        mu, s = mu + alpha * step[:d], s + alpha * step[d]
        lmin = _lmin(A0 + (mu @ Af).reshape(n, n))
        if lmin > best_l:
            best, best_l = mu, lmin
        if best_l > -target:
            return best, it
        if dec < 0.5:
            tau *= 8.0
    return best, max_iter


def certify_local(CE_scaled, R, t, target=0.0, max_iter=60):
    """(rho, lam, lower bound, Newton iterations)."""
    k = _canonical()
    U, V = canonical.frame(R, t)
    Cc = canonical.to_canonical(CE_scaled, U, V)
    y = Cc @ E0
    A0 = k.W_E.T @ Cc @ k.W_E + (k.A0_lin @ y).reshape(k.W_E.shape[1], -1)
    lam2 = linalg.eigvalsh(Cc)[1]
    try:
        nu, iters = phase1(0.5 * (A0 + A0.T), k.dirs, max_iter, target, lam2 * k.nu_iso)
    except np.linalg.LinAlgError:
        nu, iters = np.zeros(k.dirs.shape[0]), -1
    x = k.P @ y + k.N @ (k.B.T @ nu)
    lam_c, rho = x[:-1], float(x[-1])
    M = canonical.act(np.tensordot(lam_c, ef.constraints(), 1), U, V)
    lam = k.coef @ M.reshape(-1)
    ev = linalg.eigvalsh(ef.certificate_matrix(ef.objective(CE_scaled), rho, lam))
    return rho, lam, bound.lower_bound(rho, ev, ef.NORM_SQ), iters


# ------------------------------------------------------------------ degeneracy statistics
def m_matrix(CE, R):
    L = -np.concatenate([skew(R[:, c]) for c in range(3)])
    return L.T @ CE @ L


def parallax_stats(f1, f2, w, CE, R, t):
    """(R_o, S_rot, S_epi, lambda_2 / lambda_1 of M(R))."""
    R_o = kabsch(f1, f2, w)
    s_rot = float(w @ rotation_sq(f1, f2, R_o))
    s_epi = float(w @ sampson_angular(f1, f2, essential(R, t)) ** 2)
    ev = linalg.eigvalsh(m_matrix(CE, R))
    return R_o, s_rot, s_epi, float(ev[1] / max(ev[0], 1e-300))


_SWAP = np.arange(9).reshape(3, 3).T.reshape(-1)


def homography_dlt(CE):
    B2 = CE[np.ix_(_SWAP, _SWAP)]
    G2 = np.einsum("ajbj->ab", CE.reshape(3, 3, 3, 3))
    A = -B2
    for k in range(3):
        A[3 * k:3 * k + 3, 3 * k:3 * k + 3] += G2
    return linalg.eigh(A)[1][:, 0].reshape(3, 3)


def homography_cost(f1, f2, w, H):
    return float(w @ homography_sq(f1, f2, H))


# ------------------------------------------------------------------ per-solve geometry
def linear_start(CE):
    from relpose_ros.geometry.essential import decompose_essential

    _, V = linalg.eigh(CE)
    return decompose_essential(V[:, 0].reshape(3, 3, order="F"))[0]


def cheirality_counts(f1, f2, R, t):
    from relpose_ros.geometry.cheirality import triangulation_depths

    d1, d2 = triangulation_depths(f1, f2, R, t)
    return int(np.count_nonzero((d1 > 0) & (d2 > 0))), int(np.count_nonzero((d1 < 0) & (d2 < 0)))


# ------------------------------------------------------------------ problem.py's per-pair passes
def unit_rows(f):
    """(f / |f|, status) as validate_bearings decided it: 1 non-finite, 2 a zero row."""
    if not np.all(np.isfinite(f)):
        return None, 1
    s = np.max(np.abs(f), axis=1, initial=0.0)
    s = np.where(s > 0, s, 1.0)
    f = f / s[:, None]
    n = np.linalg.norm(f, axis=1)
    if np.any(n * s < 1e-12):
        return None, 2
    return f / n[:, None], 0


def epipolar_cost(f1, f2, w, R, t):
    from relpose_ros.geometry.residuals import algebraic

    return float(w @ algebraic(f1, f2, R, t) ** 2)
