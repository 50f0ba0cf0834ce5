"""The pure-numpy versions of the robust path's compiled kernels (relpose_ros/compiled/five_point.py,
scoring.py, sampson.py, rotation.py, the pose offsets of geometry.py), kept as the test oracle only:
test/unit/test_compiled_robust.py and test_second_basin.py compare the package (which runs the
kernels) with these on seeded instances. Each function is the implementation the package ran before
the kernels."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.five_point import ACT_RED, ACT_UNIT, P11, P21
from relpose_ros.geometry.residuals import cross_rows, rotation_sq
from relpose_ros import linalg
from relpose_ros.geometry.so3 import exp_so3, kabsch, project_so3_batch, skew, tangent_basis
from relpose_ros.local.lm import damped_step


# ------------------------------------------------------------------ robust.five_point.five_point_batch
def _mul11(a, b):  # product of linear polynomials (..., 4) -> (..., 10)
    p = a[..., :, None] * b[..., None, :]
    return p.reshape(p.shape[:-2] + (16,)) @ P11


def _mul21(a, b):  # quadratic (..., 10) times linear (..., 4) -> cubic (..., 20)
    p = a[..., :, None] * b[..., None, :]
    return p.reshape(p.shape[:-2] + (40,)) @ P21


def _solve_each(A, B):
    try:
        return np.linalg.solve(A, B)
    except np.linalg.LinAlgError:
        out = np.full(B.shape, np.nan)
        for i in range(A.shape[0]):
            try:
                out[i] = np.linalg.solve(A[i], B[i])
            except np.linalg.LinAlgError:
                pass
        return out


def five_point_batch(f1, f2):
    B = f1.shape[0]
    Q = (f1[:, :, :, None] * f2[:, :, None, :]).reshape(B, 5, 9)
    E = np.linalg.qr(Q.transpose(0, 2, 1), mode="complete")[0][:, :, 5:9].reshape(B, 3, 3, 4)
    EEt = _mul11(E[:, :, None], E[:, None]).sum(axis=3)
    EEtE = _mul21(EEt[:, :, :, None], E[:, None]).sum(axis=2)
    trE = _mul21((EEt[:, 0, 0] + EEt[:, 1, 1] + EEt[:, 2, 2])[:, None, None], E)
    r1, r2 = E[:, 1], E[:, 2]
    cross = np.stack([_mul11(r1[:, 1], r2[:, 2]) - _mul11(r1[:, 2], r2[:, 1]),
                      _mul11(r1[:, 2], r2[:, 0]) - _mul11(r1[:, 0], r2[:, 2]),
                      _mul11(r1[:, 0], r2[:, 1]) - _mul11(r1[:, 1], r2[:, 0])], axis=1)
    det = _mul21(cross, E[:, 0]).sum(axis=1)
    A = np.concatenate([det[:, None], (2 * EEtE - trE).reshape(B, 9, 20)], axis=1)
    Cr = _solve_each(A[:, :, :10], A[:, :, 10:])
    M = np.zeros((B, 10, 10))
    M[:, ACT_UNIT[0], ACT_UNIT[1]] = 1.0
    M[:, ACT_RED[0], :] = -Cr[:, ACT_RED[1], :]
    bad = ~np.isfinite(M).all(axis=(1, 2))
    M[bad] = 0.0
    w, V = np.linalg.eig(M)
    V = V.real
    with np.errstate(divide="ignore", invalid="ignore"):
        xyz = V[:, 6:9, :] / V[:, 9:10, :]
        Es = np.einsum("bijp,bpk->bkij", E[..., :3], xyz) + E[:, None, :, :, 3]
        Es /= np.linalg.norm(Es, axis=(2, 3), keepdims=True)
    valid = (np.abs(w.imag) <= 1e-6 * np.maximum(1.0, np.abs(w.real))) & ~bad[:, None]
    valid &= np.isfinite(Es).all(axis=(2, 3))
    Es[~valid] = 0.0
    return Es, valid


# ------------------------------------------------------------------ angular Sampson errors, MSAC scores
def sampson_angular(f1, f2, E):
    Ef2 = f2 @ E.T
    Etf1 = f1 @ E
    r = np.einsum("ij,ij->i", f1, Ef2)
    g1 = Ef2 - r[:, None] * f1
    g2 = Etf1 - r[:, None] * f2
    den = np.einsum("ij,ij->i", g1, g1) + np.einsum("ij,ij->i", g2, g2)
    return np.abs(r) / np.sqrt(np.maximum(den, 1e-300))


def sampson_angular_sq_batch(f1T, f2T, Es):
    Ef2 = Es @ f2T
    Etf1 = Es.transpose(0, 2, 1) @ f1T
    r = np.einsum("in,kin->kn", f1T, Ef2)
    r2 = r * r
    den = np.einsum("kin,kin->kn", Ef2, Ef2) + np.einsum("kin,kin->kn", Etf1, Etf1) - 2 * r2
    return r2 / np.maximum(den, 1e-300)


def msac_scores(f1, f2, Es, th):
    return np.minimum(sampson_angular_sq_batch(f1.T, f2.T, Es), th * th).sum(axis=1)


def permuted_inliers(f1, f2, perms, E, th):
    """compiled.scoring.permuted_inliers: inlier counts of each pairing row."""
    return np.array([np.count_nonzero(sampson_angular(f1, f2[p], E) <= th) for p in perms])


# ------------------------------------------------------------------ robust.rotation_model (one batch)
def rotation_msac_batch(f1, f2, w, idx, th2, best):
    """compiled.rotation.msac_batch: the batch of 2-point Kabsch samples, the best one refitted."""
    n, b = len(f1), len(idx)
    F12 = (f1[:, :, None] * f2[:, None, :]).reshape(n, 9)
    Rs = project_so3_batch(F12[idx].sum(axis=1).reshape(b, 3, 3))
    d2 = np.maximum(2.0 - 2.0 * Rs.reshape(b, 9) @ F12.T, 0.0)
    sc = np.minimum(d2, th2).sum(axis=1)
    j = int(np.argmin(sc))
    if not sc[j] < best:
        return False, best, np.zeros(n, bool)
    mask = d2[j] <= th2
    d2r = rotation_sq(f1, f2, kabsch(f1[mask], f2[mask], w[mask]))
    return True, min(sc[j], np.minimum(d2r, th2).sum()), d2r <= th2


# ------------------------------------------------------------------ local.sampson
def _metric_times(f, g, r, metric):
    if metric == "angular":
        return g - r[:, None] * f
    z2 = (f[:, 2] ** 2)[:, None]
    out = g * z2
    out[:, 2] = 0.0
    return out


def _parts(f1, f2, R, t, metric):
    E = skew(t) @ R
    g1 = f2 @ E.T
    g2 = f1 @ E
    r = np.einsum("ij,ij->i", f1, g1)
    a1 = _metric_times(f1, g1, r, metric)
    a2 = _metric_times(f2, g2, r, metric)
    D = np.maximum(np.einsum("ij,ij->i", g1, a1) + np.einsum("ij,ij->i", g2, a2), 1e-300)
    return r / np.sqrt(D), r, D, a1, a2


def residuals(f1, f2, R, t, metric="angular"):
    return _parts(f1, f2, R, t, metric)[0]


def residuals_and_jacobian(f1, f2, R, t, metric="angular"):
    e, r, D, a1, a2 = _parts(f1, f2, R, t, metric)
    s = (r / D)[:, None]
    x1 = f1 - s * a1
    x2 = -s * f1
    y1 = f2 @ R.T
    y2 = a2 @ R.T
    j_rot = x1 * (y1 @ t)[:, None] + x2 * (y2 @ t)[:, None] - np.outer(
        np.einsum("ij,ij->i", y1, x1) + np.einsum("ij,ij->i", y2, x2), t)
    j_t = (cross_rows(y1, x1) + cross_rows(y2, x2)) @ tangent_basis(t)
    inv = (1.0 / np.sqrt(D))[:, None]
    return e, np.hstack([j_rot, j_t]) * inv


def loss(s, c, kind="cauchy"):
    c2 = c * c
    if kind == "squared":
        return s, np.ones_like(s)
    if kind == "cauchy":
        return c2 * np.log1p(s / c2), 1.0 / (1.0 + s / c2)
    if kind == "huber":
        big = s > c2
        rs = np.sqrt(np.maximum(s, 1e-300))
        return np.where(big, 2.0 * c * rs - c2, s), np.where(big, c / rs, 1.0)
    if kind == "truncated":
        inl = s <= c2
        return np.where(inl, s, c2), inl.astype(float)
    raise ValueError(kind)


def refine(f1, f2, R, t, scale, weights=None, kind="cauchy", metric="angular", max_iter=30, tol=1e-8):
    w = np.ones(len(f1)) if weights is None else np.asarray(weights, float)
    t = t / np.linalg.norm(t)
    e, J = residuals_and_jacobian(f1, f2, R, t, metric)
    rho, drho = loss(e * e, scale, kind)
    f = float(w @ rho)
    mu, it = 1e-4, 0
    while it < max_iter:
        it += 1
        wi = w * drho
        H = J.T @ (wi[:, None] * J)
        g = J.T @ (wi * e)
        if not np.all(np.isfinite(H)):
            break
        improved = False
        while mu < 1e10:
            step, ok = damped_step(H, g, mu)
            if not ok:
                mu *= 10.0
                continue
            R2 = exp_so3(step[:3]) @ R
            t2 = t + tangent_basis(t) @ step[3:]
            t2 /= math.sqrt(t2 @ t2)
            e2 = residuals(f1, f2, R2, t2, metric)
            rho2, _ = loss(e2 * e2, scale, kind)
            f2c = float(w @ rho2)
            if f2c < f:
                improved = True
                break
            mu *= 10.0
        if not improved:
            break
        rel = (f - f2c) / max(f, 1e-300)
        R, t, f = R2, t2, f2c
        mu = max(mu * 0.1, 1e-12)
        e, J = residuals_and_jacobian(f1, f2, R, t, metric)
        drho = loss(e * e, scale, kind)[1]
        if rel < tol:
            break
    return R, t, f, e, it


# ------------------------------------------------- degeneracy.basins (compiled.geometry.uncovered_mahalanobis2)
def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R in numpy (the oracle of the compiled geometry.so3.log_so3), robust near 0 and pi."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * w
    if np.pi - th < 1e-4:
        B = 0.5 * (R + np.eye(3))
        axis = B[:, int(np.argmax(np.diag(B)))]
        axis = axis / np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * np.sin(th)) * w


def pose_offset(R0: np.ndarray, t0: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(dθ, dτ) of the pose (R, t) from (R0, t0) in the coordinates of the covariance: the left
    rotation vector of R R0ᵀ and the log map of the unit t on the sphere at t0 (an antipodal t is π
    away, not 0)."""
    t0 = np.asarray(t0, float) / linalg.norm(t0)
    t = np.asarray(t, float) / linalg.norm(t)
    u = t - (t @ t0) * t0
    nu = linalg.norm(u)
    ang = float(np.arctan2(nu, t @ t0))
    d = u / nu * ang if nu > 1e-15 else (np.zeros(3) if ang < 1.0 else tangent_basis(t0)[:, 0] * np.pi)
    return np.concatenate([log_so3(np.asarray(R, float) @ np.asarray(R0, float).T), tangent_basis(t0).T @ d])
