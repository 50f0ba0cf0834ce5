"""The robust Sampson refinement's inner loops (local.sampson documents the cost, the metrics, the
losses and the Levenberg-Marquardt): residuals, Jacobian, IRLS normal equations and the whole LM
loop over SO(3) x S^2, one pass over the pairs per evaluation."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import exp_so3, frame, skew_times, spd_inverse
from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.lm import _damped_step

ANGULAR, PINHOLE = 0, 1  # metric codes
CAUCHY, HUBER, TRUNCATED, SQUARED = 0, 1, 2, 3  # loss codes


@kernel
def _pair(f1, f2, E, i, metric, g1, g2, a1, a2):
    """(r, D) of pair i, filling g1 = E f2, g2 = E^T f1 and a_k = A_k g_k (local.sampson)."""
    for a in range(3):
        g1[a] = E[a, 0] * f2[i, 0] + E[a, 1] * f2[i, 1] + E[a, 2] * f2[i, 2]
        g2[a] = E[0, a] * f1[i, 0] + E[1, a] * f1[i, 1] + E[2, a] * f1[i, 2]
    r = f1[i, 0] * g1[0] + f1[i, 1] * g1[1] + f1[i, 2] * g1[2]
    if metric == ANGULAR:
        for a in range(3):
            a1[a] = g1[a] - r * f1[i, a]
            a2[a] = g2[a] - r * f2[i, a]
    else:
        z1, z2 = f1[i, 2] * f1[i, 2], f2[i, 2] * f2[i, 2]
        for a in range(2):
            a1[a] = g1[a] * z1
            a2[a] = g2[a] * z2
        a1[2] = 0.0
        a2[2] = 0.0
    D = (g1[0] * a1[0] + g1[1] * a1[1] + g1[2] * a1[2]) + (g2[0] * a2[0] + g2[1] * a2[1] + g2[2] * a2[2])
    return r, max(D, 1e-300)


@kernel
def residuals(f1, f2, R, t, metric):
    """Signed Sampson errors e (N,) for (R, t)."""
    E = skew_times(t, R)
    g1, g2, a1, a2 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    e = np.empty(f1.shape[0])
    for i in range(f1.shape[0]):
        r, D = _pair(f1, f2, E, i, metric, g1, g2, a1, a2)
        e[i] = r / math.sqrt(D)
    return e


@kernel
def residuals_and_jacobian(f1, f2, R, t, metric):
    """(e (N,), J (N, 5)) over (w: R <- exp([w]x) R, d: t <- normalize(t + B d)), B the tangent
    basis of frame(., t) (local.sampson.residuals_and_jacobian gives the derivation)."""
    n = f1.shape[0]
    E = skew_times(t, R)
    B = frame(R, t)[0]
    g1, g2, a1, a2 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    x1, x2, y1, y2, c = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    e = np.empty(n)
    J = np.empty((n, 5))
    for i in range(n):
        r, D = _pair(f1, f2, E, i, metric, g1, g2, a1, a2)
        sq = math.sqrt(D)
        e[i] = r / sq
        s = r / D
        for a in range(3):
            x1[a] = f1[i, a] - s * a1[a]
            x2[a] = -s * f1[i, a]
            y1[a] = R[a, 0] * f2[i, 0] + R[a, 1] * f2[i, 1] + R[a, 2] * f2[i, 2]
            y2[a] = R[a, 0] * a2[0] + R[a, 1] * a2[1] + R[a, 2] * a2[2]
        y1t = y1[0] * t[0] + y1[1] * t[1] + y1[2] * t[2]
        y2t = y2[0] * t[0] + y2[1] * t[1] + y2[2] * t[2]
        yx = (y1[0] * x1[0] + y1[1] * x1[1] + y1[2] * x1[2]) + (y2[0] * x2[0] + y2[1] * x2[1] + y2[2] * x2[2])
        for a in range(3):
            J[i, a] = (x1[a] * y1t + x2[a] * y2t - yx * t[a]) / sq
            b, d = (a + 1) % 3, (a + 2) % 3
            c[a] = (y1[b] * x1[d] - y1[d] * x1[b]) + (y2[b] * x2[d] - y2[d] * x2[b])
        for k in range(2):
            J[i, 3 + k] = (c[0] * B[0, k] + c[1] * B[1, k] + c[2] * B[2, k]) / sq
    return e, J


@kernel
def _rho(s, c, kind):
    """(rho(s), rho'(s)) of one squared residual at scale c (local.sampson.loss)."""
    c2 = c * c
    if kind == CAUCHY:
        return c2 * math.log1p(s / c2), 1.0 / (1.0 + s / c2)
    if kind == HUBER:
        if s > c2:
            rs = math.sqrt(max(s, 1e-300))
            return 2.0 * c * rs - c2, c / rs
        return s, 1.0
    if kind == TRUNCATED:
        return (s, 1.0) if s <= c2 else (c2, 0.0)
    return s, 1.0


@kernel
def loss(s, c, kind):
    """(rho(s), rho'(s)) for squared residuals s (N,)."""
    rho, drho = np.empty(s.shape[0]), np.empty(s.shape[0])
    for i in range(s.shape[0]):
        rho[i], drho[i] = _rho(s[i], c, kind)
    return rho, drho


@kernel
def _cost(f1, f2, R, t, w, c, kind, metric):
    e = residuals(f1, f2, R, t, metric)
    f = 0.0
    for i in range(e.shape[0]):
        f += w[i] * _rho(e[i] * e[i], c, kind)[0]
    return f


@kernel
def _normal_equations(e, J, w, c, kind):
    """(H, g) = (J^T W J, J^T W e), W = diag(w rho'(e^2)) (IRLS)."""
    H = np.zeros((5, 5))
    g = np.zeros(5)
    for i in range(e.shape[0]):
        wi = w[i] * _rho(e[i] * e[i], c, kind)[1]
        for a in range(5):
            ja = wi * J[i, a]
            g[a] += ja * e[i]
            for b in range(a, 5):
                H[a, b] += ja * J[i, b]
    for a in range(5):
        for b in range(a):
            H[a, b] = H[b, a]
    return H, g


@kernel
def _descent(f1, f2, R, t, H, g, mu, f, w, c, kind, metric):
    """(improved, R2, t2, cost, mu): the first damped step (mu x10 after each failure, while mu <
    1e10) that lowers the robust cost f; H, g 5x5 over (rotation, direction) or 3x3 (rotation only)."""
    while mu < 1e10:
        step, ok = _damped_step(H, g, mu)
        if not ok:
            mu *= 10.0
            continue
        R2 = exp_so3(step[0], step[1], step[2]) @ R
        t2 = t
        if H.shape[0] == 5:
            B = frame(R, t)[0]
            t2 = np.empty(3)
            for a in range(3):
                t2[a] = t[a] + (B[a, 0] * step[3] + B[a, 1] * step[4])
            t2 = t2 / math.sqrt(t2[0] * t2[0] + t2[1] * t2[1] + t2[2] * t2[2])
        f2c = _cost(f1, f2, R2, t2, w, c, kind, metric)
        if f2c < f:
            return True, R2, t2, f2c, mu
        mu *= 10.0
    return False, R, t, f, mu


@kernel
def refine(f1, f2, R, t, c, w, kind, metric, max_iter, tol):
    """(R, t, cost, e, iterations) of local.sampson.refine: LM with damping mu diag(H), a step
    taken only when the robust cost decreases, stop on a relative decrease below tol."""
    t = t / math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    e, J = residuals_and_jacobian(f1, f2, R, t, metric)
    f = 0.0
    for i in range(e.shape[0]):
        f += w[i] * _rho(e[i] * e[i], c, kind)[0]
    mu, it = 1e-4, 0
    while it < max_iter:
        it += 1
        H, g = _normal_equations(e, J, w, c, kind)
        if not np.all(np.isfinite(H)):
            break
        improved, R2, t2, f2c, mu = _descent(f1, f2, R, t, H, g, mu, f, w, c, kind, metric)
        if not improved:
            break
        rel = (f - f2c) / max(f, 1e-300)
        R, t, f = R2, t2, f2c
        mu = max(mu * 0.1, 1e-12)
        e, J = residuals_and_jacobian(f1, f2, R, t, metric)
        if rel < tol:
            break
    return R, t, f, e, it


@kernel
def _profile_cost(f1, f2, R, t, c, w, kind, metric, max_iter, tol):
    """min over R of sum w rho(e^2) at fixed unit t, from R: Gauss-Newton on the rotation block of
    the normal equations, damped only when a step fails (_descent)."""
    f = _cost(f1, f2, R, t, w, c, kind, metric)
    mu = 1e-8
    for _ in range(max_iter):
        e, J = residuals_and_jacobian(f1, f2, R, t, metric)
        H, g = _normal_equations(e, J, w, c, kind)
        improved, R2, _, f2c, mu = _descent(f1, f2, R, t, H[:3, :3].copy(), g[:3].copy(), mu, f, w, c, kind, metric)
        if not improved:
            break
        rel = (f - f2c) / max(f, 1e-300)
        R, f = R2, f2c
        mu = max(mu * 0.1, 1e-12)
        if rel < tol:
            break
    return f


@kernel
def _eig2(S):
    """(lam ascending, U columns) of a symmetric 2x2 matrix."""
    a, b, d = S[0, 0], 0.5 * (S[0, 1] + S[1, 0]), S[1, 1]
    m, r = 0.5 * (a + d), math.sqrt(0.25 * (a - d) * (a - d) + b * b)
    lam = np.array([m - r, m + r])
    U = np.empty((2, 2))
    if r == 0.0:
        U[0, 0], U[1, 0], U[0, 1], U[1, 1] = 1.0, 0.0, 0.0, 1.0
        return lam, U
    phi = 0.5 * math.atan2(2.0 * b, a - d)  # the larger eigenvalue's axis
    U[0, 1], U[1, 1] = math.cos(phi), math.sin(phi)
    U[0, 0], U[1, 0] = -math.sin(phi), math.cos(phi)
    return lam, U


@kernel
def widen_direction(f1, f2, R, t, S, A, g, c, w, kind, metric, probe, max_factor, max_iter, tol):
    """(S', factors) of local.covariance.profile_widened on the 5x5 (dtheta, dtau) covariance S:
    the profile's rise from t (both ends with R re-optimized) at +-probe sigma along each principal
    axis of the direction block, less its first-order term 2 g_p . d, against the quadratic model
    d^T H_p d (g_p, H_p: the half gradient g and the curvature A of the cost with the rotation
    eliminated), the axis' variance times max(1, model / rise), the rotation's distribution given
    the direction kept."""
    t = t / math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    lam, U = _eig2(S[3:, 3:])
    factors = np.ones(2)
    if not (lam[0] > 0.0 and math.isfinite(lam[1])):
        return S.copy(), factors
    Ainv, ok = spd_inverse(np.ascontiguousarray(A[:3, :3]))
    if not ok:
        return S.copy(), factors
    Art = np.ascontiguousarray(A[:3, 3:])
    AinvArt = Ainv @ Art
    Hp = A[3:, 3:] - np.ascontiguousarray(Art.T) @ AinvArt
    gp0 = g[3] - (AinvArt[0, 0] * g[0] + AinvArt[1, 0] * g[1] + AinvArt[2, 0] * g[2])
    gp1 = g[4] - (AinvArt[0, 1] * g[0] + AinvArt[1, 1] * g[1] + AinvArt[2, 1] * g[2])
    f0 = _profile_cost(f1, f2, R, t, c, w, kind, metric, max_iter, tol)
    B = frame(R, t)[0]
    td = np.empty(3)
    for j in range(2):
        for sign in (1.0, -1.0):
            d0, d1 = sign * probe * math.sqrt(lam[j]) * U[0, j], sign * probe * math.sqrt(lam[j]) * U[1, j]
            model = d0 * (Hp[0, 0] * d0 + Hp[0, 1] * d1) + d1 * (Hp[1, 0] * d0 + Hp[1, 1] * d1)
            for a in range(3):
                td[a] = t[a] + B[a, 0] * d0 + B[a, 1] * d1
            td = td / math.sqrt(td[0] * td[0] + td[1] * td[1] + td[2] * td[2])
            rise = _profile_cost(f1, f2, R, td, c, w, kind, metric, max_iter, tol) - f0 - 2.0 * (gp0 * d0 + gp1 * d1)
            ratio = model / rise if rise > model / max_factor else max_factor
            factors[j] = max(factors[j], ratio)
    if factors[0] == 1.0 and factors[1] == 1.0:
        return S.copy(), factors
    Stt = np.zeros((2, 2))
    Sinv = np.zeros((2, 2))
    for j in range(2):
        for a in range(2):
            for b in range(2):
                Stt[a, b] += U[a, j] * lam[j] * factors[j] * U[b, j]
                Sinv[a, b] += U[a, j] * U[b, j] / lam[j]
    K = np.ascontiguousarray(S[:3, 3:]) @ Sinv
    out = S.copy()
    out[3:, 3:] = Stt
    KS = K @ Stt
    out[:3, 3:] = KS
    out[3:, :3] = KS.T
    out[:3, :3] = S[:3, :3] + K @ (Stt - np.ascontiguousarray(S[3:, 3:])) @ np.ascontiguousarray(K.T)
    return out, factors
