"""6x6 pose covariance of a two-view relative pose (no ROS, numpy only).

Layout (geometry_msgs/PoseWithCovariance): row-major over (x, y, z, rot X, rot Y, rot Z).
Rotation error is a left perturbation R = exp([dθ]x) R̂, i.e. small angles about the axes of the
reference frame (camera 1, the header's frame_id).

Choice: Gauss-Newton. With residuals r_i = t · (f1_i × R f2_i) (the cost of the solver) and
the 5-dof Jacobian J over (dθ ∈ R³, dτ ∈ R² in the tangent plane of the unit t),
Σ5 = σ² (Jᵀ W J)⁻¹ with σ² = Σ w_i r_i² / (N − 5) (residual variance at the optimum). The position
block is B Σττ Bᵀ (direction uncertainty, B a tangent basis of t) plus UNOBSERVABLE_VARIANCE · t tᵀ:
the magnitude of the translation (scale) is unobservable from two views, so the variance along t is
huge. Directions without information (singular Hessian) also get UNOBSERVABLE_VARIANCE.
Pure rotation: t is meaningless, the whole position block is UNOBSERVABLE_VARIANCE · I, and the
rotation block comes from the alignment residuals e_i = f1_i × R f2_i (3-vectors, 2N − 3 dof).
sampson_covariance: the same Gauss-Newton construction on the geometric cost of local/sampson.py
(the published, refined pose), residuals the Sampson errors, σ² from them.
"""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.geometry.so3 import skew, tangent_basis
from relpose_ros.local.sampson import influence_slope, loss, residuals_and_jacobian, widen_direction

UNOBSERVABLE_VARIANCE = 1.0e4  # m² in units of |t| = 1: "unknown", yet keeps the matrix well conditioned
_EIG_RTOL = 1e-12
MAX_LEVERAGE = 0.99  # hat values are clipped here in the sandwich's (1 - h)^2
PROBE_SIGMAS = 2.0  # profile_widened probes the direction's cost on this sigma contour
MAX_WIDENING = 1.0e4  # variance factor of a direction whose profile does not rise (not determined)
PROFILE_STEPS = 2  # Gauss-Newton steps on the rotation per probe (two reach the profile to ~0.1%: docs/accuracy.md)


def epipolar_jacobian(f1, f2, R, t) -> tuple[np.ndarray, np.ndarray]:
    """Residuals r (N,) and Jacobian (N, 5) over (dθ left perturbation, dτ tangent of t)."""
    g = f2 @ R.T  # R f2_i
    m = np.cross(f1, g)
    r = m @ t
    j_rot = np.sum(f1 * g, axis=1)[:, None] * t - (g @ t)[:, None] * f1
    return r, np.hstack([j_rot, m @ tangent_basis(t)])


def safe_covariance(H: np.ndarray, sigma2: float, big: float = UNOBSERVABLE_VARIANCE) -> np.ndarray:
    """σ² H⁻¹ for a PSD H; directions with (near-)zero curvature get variance `big`."""
    lam, V = linalg.eigh(0.5 * (H + H.T), lower=True)
    ok = lam > _EIG_RTOL * max(float(lam.max()), 0.0)
    var = np.where(ok, sigma2 / np.where(ok, lam, 1.0), big)
    return (V * np.minimum(var, big)) @ V.T


def _prepare(f1, f2, weights):
    f1 = np.asarray(f1, float)
    f2 = np.asarray(f2, float)
    f1 = f1 / np.linalg.norm(f1, axis=1, keepdims=True)
    f2 = f2 / np.linalg.norm(f2, axis=1, keepdims=True)
    w = np.ones(len(f1)) if weights is None else np.asarray(weights, float).reshape(-1)
    return f1, f2, w


def relative_pose_covariance(f1, f2, R, t, weights=None, big: float = UNOBSERVABLE_VARIANCE) -> np.ndarray:
    """6x6 covariance of (position = unit t, rotation) at the optimum (R, t); see module docstring."""
    f1, f2, w = _prepare(f1, f2, weights)
    t = np.asarray(t, float) / np.linalg.norm(t)
    r, J = epipolar_jacobian(f1, f2, np.asarray(R, float), t)
    return gauss_newton_covariance(r, J, w, t, big)


def sampson_covariance(f1, f2, R, t, weights=None, scale: float | None = None, kind: str = "cauchy",
                       metric: str = "angular", big: float = UNOBSERVABLE_VARIANCE,
                       pooled_floor: bool = False) -> np.ndarray:
    """6x6 covariance from the geometric cost of local/sampson.py at its optimum (R, t): the plain one
    of sampson_covariances, or with pooled_floor its floored one."""
    plain, floored = sampson_covariances(f1, f2, R, t, weights, scale, kind, metric, big, pooled_floor)
    return floored if pooled_floor else plain


def sampson_covariances(f1, f2, R, t, weights=None, scale: float | None = None, kind: str = "cauchy",
                        metric: str = "angular", big: float = UNOBSERVABLE_VARIANCE,
                        pooled_floor: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(plain, floored) 6x6 covariances from the geometric cost of local/sampson.py at its optimum
    (R, t), from one pass over the pairs (floored None unless pooled_floor).

    Residuals: the Sampson errors e_i (radians for metric "angular"), Jacobian over the same
    (dθ, dτ) as epipolar_jacobian. Without a robust loss (scale None): σ² (Jᵀ W J)⁻¹ with
    σ² = Σ w e² / (N − 5). With one, the M-estimator's sandwich A⁻¹ B A⁻¹ with
    A = Σ w psi' J Jᵀ, B = Σ (w psi)² / (1 − h)² J Jᵀ, psi(e) = rho'(e²) e the influence function
    (Huber 1964), h = w psi' J A⁻¹ Jᵀ the leverage: down-weighted pairs leave both the Hessian and
    the residual spread, and the loss' lower efficiency is accounted for. The (1 − h)² is the HC3
    correction (MacKinnon and White, J. Econometrics 1985; Long and Ervin, Am. Stat. 2000): a
    fitted residual is smaller than its error by about (1 − h), and the plain sandwich (or its
    n/(n − 5) version) was optimistic by that on the pairs the fit leans on (docs/accuracy.md).
    floored: never narrower, in any direction, than the same sandwich with B pooled over the
    pairs, φ A with φ = Σ (w psi)² / (1 − h)² / Σ w psi' (σ² A⁻¹ for least squares; Huber's
    E psi² / (E psi')² (JᵀJ)⁻¹ for his loss, *Robust Statistics*, 1981, §7.6): B weighs each pair's
    residual by its own J Jᵀ, so along a direction few pairs determine (the rotation-translation
    coupling of a narrow field of view) it rests on their few residuals and can come out several
    times too small (docs/accuracy.md). The result is above both (loewner_max, minimal in the frame
    of φ A⁻¹). Only for losses with psi' >= 0 (squared, huber): a redescending one makes φ A⁻¹
    meaningless, and the sandwich is returned as it is. Least squares: both the Gauss-Newton one."""
    f1, f2, w = _prepare(f1, f2, weights)
    t = np.asarray(t, float) / linalg.norm(t)
    e, J = residuals_and_jacobian(f1, f2, np.asarray(R, float), t, metric)
    if scale is None:
        cov = gauss_newton_covariance(e, J, w, t, big)
        return cov, cov if pooled_floor else None
    s = e * e
    slope = w * influence_slope(s, scale, kind)
    n_eff = float(np.count_nonzero(slope > 0))
    if n_eff <= 5:
        return big * np.eye(6), big * np.eye(6) if pooled_floor else None
    A = _curvature(J, slope)
    A_inv = safe_covariance(A, 1.0, big)
    psi = w * loss(s, scale, kind)[1] * e
    h = np.clip(leverages(J, slope, A), 0.0, MAX_LEVERAGE)
    meat = psi * psi / (1.0 - h) ** 2
    S5 = A_inv @ (J.T @ (meat[:, None] * J)) @ A_inv
    if not pooled_floor:
        return _embed(S5, t, big), None
    floored = S5
    if slope.min() >= 0.0:  # not for a redescending loss (cauchy: psi' < 0 beyond c)
        floored = loewner_max(S5, float(meat.sum()) / float(slope.sum()) * A_inv)
    return _embed(S5, t, big), _embed(floored, t, big)


def loewner_max(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """A symmetric Z >= X and Z >= Y (positive semidefinite differences) for X, Y PSD with Y
    positive definite: in the frame where Y is the identity, X's eigenvalues below 1 are raised to 1
    (Y^1/2 max(I, Y^-1/2 X Y^-1/2) Y^1/2), so Z = X wherever X already covers Y. A minimal upper
    bound, not a least one (the Loewner order has none), and not symmetric in X, Y. X when Y is not
    positive definite."""
    lam, V = linalg.eigh(0.5 * (Y + Y.T), lower=True)
    if not lam.min() > 0.0:
        return X
    L = V * np.sqrt(lam)  # Y = L L^T
    Li = V / np.sqrt(lam)  # L^-T
    mu, U = linalg.eigh(Li.T @ X @ Li, lower=True)
    M = L @ U
    Z = (M * np.maximum(mu, 1.0)) @ M.T
    return 0.5 * (Z + Z.T)


def profile_widened(f1, f2, R, t, cov, weights=None, scale: float | None = None, kind: str = "cauchy",
                    metric: str = "angular", big: float = UNOBSERVABLE_VARIANCE) -> tuple[np.ndarray, np.ndarray]:
    """(cov', factors): the 6x6 covariance cov of sampson_covariance at (R, t), its translation
    direction widened to the cost's profile over the uncertainty it claims.

    cov is built from the Gauss-Newton curvature of the cost at the optimum (a Wald region). At
    small baselines that curvature overstates how fast the cost rises over the region it claims
    (Gauss-Newton drops the residual-curvature term, and the cost is flatter still a few sigma
    out), so the truth falls outside the claimed regions far more often than their level says,
    while the likelihood-ratio region (where the profile rises by the chi-square quantile) keeps
    closer to it (Bates and Watts, *Nonlinear Regression Analysis and Its Applications*, 1988,
    ch. 6; docs/accuracy.md measures both). Here, along each principal axis u_j of the direction
    block at +-PROBE_SIGMAS sigma_j: the profile's rise (R re-optimized,
    local.sampson.widen_direction), less its first-order term 2 g_p . d (zero at a converged
    optimum; it keeps a pose a few iterations short of it from reading as flat), against the
    quadratic model d^T H_p d (H_p the Schur complement of the rotation block in
    A = J^T diag(w psi') J, the curvature the sandwich uses); the variance along u_j is multiplied
    by max(1, model / rise) over both signs (never narrowed; MAX_WIDENING when the profile does
    not rise: the direction is not determined, or the pose is far short of the cost's minimum).
    The rotation keeps its distribution given the direction (the regression K = S_rt S_tt^-1 and
    the conditional covariance are unchanged), so it widens with the direction it is coupled to.
    factors: the two variance factors (1 = the quadratic model held)."""
    f1, f2, w = _prepare(f1, f2, weights)
    t = np.asarray(t, float) / linalg.norm(t)
    S = tangent_covariance(cov, t)
    if not np.all(np.isfinite(S)) or S[3:, 3:].trace() >= 0.1 * big:  # the direction is not determined anyway
        return cov, np.ones(2)
    c = 1.0 if scale is None else scale
    e, J = residuals_and_jacobian(f1, f2, R, t, metric)
    s = e * e
    A, g = _curvature(J, w * influence_slope(s, c, kind)), J.T @ (w * loss(s, c, kind)[1] * e)
    S2, factors = widen_direction(f1, f2, R, t, S, A, g, c, w, kind, metric, PROBE_SIGMAS, MAX_WIDENING, PROFILE_STEPS)
    return (cov, factors) if np.all(factors == 1.0) else (_embed(S2, t, big), factors)


def _curvature(J: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """A = J^T diag(slope) J: the Gauss-Newton curvature of sum w rho(e^2) with slope = w psi'(e) (the
    sandwich's bread, and profile_widened's quadratic model)."""
    return J.T @ (slope[:, None] * J)


def leverages(J: np.ndarray, v: np.ndarray, A: np.ndarray | None = None) -> np.ndarray:
    """Hat values h_i = v_i J_i A^+ J_i^T of the weighted least-squares fit, A = J^T diag(v) J
    (given or formed here): the share of its own fitted value pair i determines (Hoaglin and Welsch,
    *The hat matrix in regression and ANOVA*, 1978; they sum to the rank, 5)."""
    A = J.T @ (v[:, None] * J) if A is None else A
    return v * np.einsum("ij,jk,ik->i", J, linalg.pinv(A), J)


def gauss_newton_covariance(r: np.ndarray, J: np.ndarray, w: np.ndarray, t: np.ndarray,
                            big: float = UNOBSERVABLE_VARIANCE) -> np.ndarray:
    """6x6 (position, rotation) covariance from residuals r (N,), Jacobian J (N, 5) over
    (dθ, dτ) and weights w: σ² (Jᵀ W J)⁻¹ with σ² = Σ w r² / (N − 5)."""
    dof = len(r) - 5
    if dof <= 0:
        return big * np.eye(6)
    sigma2 = float(w @ r**2) / dof
    return _embed(safe_covariance(J.T @ (w[:, None] * J), sigma2, big), t, big)


def _embed(S5: np.ndarray, t: np.ndarray, big: float) -> np.ndarray:
    """(dθ, dτ) covariance -> 6x6 (position, rotation): position block B Σττ Bᵀ + big t tᵀ."""
    M = np.zeros((6, 5))
    M[:3, 3:] = tangent_basis(t)
    M[3:, :3] = np.eye(3)
    cov = M @ S5 @ M.T
    cov[:3, :3] += big * np.outer(t, t)
    return 0.5 * (cov + cov.T)


def tangent_covariance(cov: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 5x5 (dθ, dτ) block of a 6x6 covariance built by _embed (the inverse map; the unobservable
    variance along t drops out because the tangent basis is orthogonal to t)."""
    M = np.zeros((6, 5))
    M[:3, 3:] = tangent_basis(np.asarray(t, float) / linalg.norm(t))
    M[3:, :3] = np.eye(3)
    return M.T @ cov @ M


def direction_sigma_deg(cov: np.ndarray, t: np.ndarray) -> float:
    """1σ angle (degrees) of the translation direction: the larger principal standard deviation
    of the position block in the plane orthogonal to the unit t (the covariance of a unit vector)."""
    B = tangent_basis(np.asarray(t, float) / linalg.norm(t))
    lam = linalg.eigvalsh(B.T @ cov[:3, :3] @ B, lower=True)
    return float(np.degrees(np.sqrt(max(float(lam[-1]), 0.0))))


def rotation_only_covariance(f1, f2, R, weights=None, big: float = UNOBSERVABLE_VARIANCE) -> np.ndarray:
    """6x6 covariance for a pure rotation: position unobservable, rotation from f1 × R f2 residuals."""
    f1, f2, w = _prepare(f1, f2, weights)
    g = f2 @ np.asarray(R, float).T
    e = np.cross(f1, g)
    J = np.stack([-skew(a) @ skew(b) for a, b in zip(f1, g)])  # (N, 3, 3)
    dof = 2 * len(f1) - 3
    cov = big * np.eye(6)
    if dof > 0:
        H = np.einsum("n,nki,nkj->ij", w, J, J)
        cov[3:, 3:] = safe_covariance(H, float(w @ np.sum(e**2, axis=1)) / dof, big)
    return cov
