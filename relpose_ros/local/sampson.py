"""Geometric refinement after the certificate: a robust Sampson cost over SO(3) x S^2.

The certificate proves the global optimum of the algebraic cost sum w (t . (f1 x R f2))^2 (seed
eq. 3); this module moves that pose to the minimum of a geometric cost, the first-order distance
of each bearing pair to the epipolar constraint f1^T E f2 = 0, E = [t]x R:

    e_i = r_i / sqrt(D_i),  r_i = f1_i^T E f2_i,  D_i = g1^T A1 g1 + g2^T A2 g2,
    g1 = E f2_i (gradient in camera 1), g2 = E^T f1_i (gradient in camera 2).

metric "angular": A_k = I - f_k f_k^T (tangent plane of the unit bearing; e in radians, valid for
any field of view, including bearings behind the image plane). metric "pinhole": A_k = z_k^2
diag(1, 1, 0) with z_k = f_k[2], the classic image-plane Sampson error of x = f / z (normalized
units; needs z > 0). Both equal pixels / focal near the optical axis.

The cost is sum_i w_i rho(e_i^2) with a robust loss rho at scale c (the inlier threshold in
the same units). Levenberg-Marquardt on Gauss-Newton normal equations with IRLS weights
rho'(e^2), left rotation perturbation R <- exp([w]x) R (camera-1 axes, as local/covariance.py)
and t <- normalize(t + B d), B = tangent_basis(t).

The four symmetric solutions (seed eq. 20-21) share E up to sign ([t]x P_t = -[t]x), hence the
same geometric cost: one refinement per distinct E, then cheirality picks among the four.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from relpose_ros import linalg
from relpose_ros.compiled import sampson as compiled_sampson
from relpose_ros.geometry.cheirality import cheirality_counts
from relpose_ros.geometry.essential import reflect_about, symmetric_candidates
from relpose_ros.geometry.so3 import skew

METRICS = ("angular", "pinhole")
LOSSES = ("cauchy", "huber", "truncated", "squared")
MIN_PAIRS = 6  # 5 dof: fewer pairs leave no residual to estimate anything from
SCREEN_ITERATIONS = 5  # with several starts: each runs this many iterations, the best one continues
SAME_START_DEG = 0.5  # starts whose essential matrices are this close share a basin: one refinement


@dataclass(frozen=True)
class SampsonFit:
    """A refined pose, its robust geometric cost and the residuals e (all input pairs)."""

    R: np.ndarray
    t: np.ndarray
    cost: float
    residuals: np.ndarray
    iterations: int
    start: int  # index of the start that produced it
    cheirality: int  # pairs in front of both cameras


# ------------------------------------------------------------------------------------ residuals
_METRIC = {"angular": compiled_sampson.ANGULAR, "pinhole": compiled_sampson.PINHOLE}
_LOSS = {"cauchy": compiled_sampson.CAUCHY, "huber": compiled_sampson.HUBER,
         "truncated": compiled_sampson.TRUNCATED, "squared": compiled_sampson.SQUARED}


def _code(table: dict, name: str, what: str, names) -> int:
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; expected one of {names}")
    return table[name]


def _arrays(f1, f2, R, t):
    c = np.ascontiguousarray
    return c(f1, dtype=float), c(f2, dtype=float), c(R, dtype=float), c(t, dtype=float)


def residuals(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray,
              metric: str = "angular") -> np.ndarray:
    """Signed Sampson errors e (N,) of unit bearings for (R, t) (module docstring); compiled."""
    return compiled_sampson.residuals(*_arrays(f1, f2, R, t), _code(_METRIC, metric, "metric", METRICS))


def residuals_and_jacobian(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray,
                           metric: str = "angular") -> tuple[np.ndarray, np.ndarray]:
    """(e (N,), J (N, 5)) with J over (w: R <- exp([w]x) R, d: t <- normalize(t + B d)), B =
    tangent_basis(t); compiled.

    de = [x1^T dE f2 + x2^T dE a2] / sqrt(D) with x1 = f1 - (r/D) a1, x2 = -(r/D) f1; for
    dE = [t]x [e_k]x R, x^T dE y = e_k . (R y x (x x t)); for dE = [b_j]x R, b_j . (R y x x)."""
    return compiled_sampson.residuals_and_jacobian(*_arrays(f1, f2, R, t),
                                                   _code(_METRIC, metric, "metric", METRICS))


# ------------------------------------------------------------------------------------ robust loss
def loss(s: np.ndarray, c: float, kind: str = "cauchy") -> tuple[np.ndarray, np.ndarray]:
    """(rho(s), rho'(s)) for squared residuals s at scale c (rho(s) ~ s for s << c^2): cauchy
    c^2 log(1 + s / c^2); huber s below c^2, 2 c sqrt(s) - c^2 above; truncated min(s, c^2);
    squared s. Compiled."""
    s = np.asarray(s, dtype=float)
    rho, drho = compiled_sampson.loss(np.ascontiguousarray(s.reshape(-1)), float(c),
                                      _code(_LOSS, kind, "loss", LOSSES))
    return rho.reshape(s.shape), drho.reshape(s.shape)


def influence_slope(s: np.ndarray, c: float, kind: str = "cauchy") -> np.ndarray:
    """d psi / d e at e^2 = s, psi(e) = rho'(e^2) e the influence function: rho' + 2 s rho''
    (negative beyond c for redescending losses). The M-estimator's expected Hessian weight."""
    if kind == "squared":
        return np.ones_like(s)
    if kind == "cauchy":
        u = s / (c * c)
        return (1.0 - u) / (1.0 + u) ** 2
    if kind in ("huber", "truncated"):
        return (s <= c * c).astype(float)
    raise ValueError(f"unknown loss {kind!r}; expected one of {LOSSES}")


def geometric_cost(f1, f2, R, t, scale: float, weights=None, kind: str = "cauchy",
                   metric: str = "angular") -> float:
    """sum_i w_i rho(e_i^2) (module docstring)."""
    e = residuals(f1, f2, R, t, metric)
    w = np.ones(len(e)) if weights is None else weights
    return float(w @ loss(e * e, scale, kind)[0])


# ------------------------------------------------------------------------------------ LM
def refine(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray, scale: float, weights=None,
           kind: str = "cauchy", metric: str = "angular", max_iter: int = 30, tol: float = 1e-8):
    """Levenberg-Marquardt from (R, t) on sum w rho(e^2). Returns (R, t, cost, e, iterations).

    Gauss-Newton with IRLS weights w rho'(e^2) (PoseLib-style), damping mu diag(H); a step is
    taken only if the robust cost decreases. Stops on a relative decrease below tol. Compiled
    (relpose_ros.compiled.sampson.refine)."""
    w = np.ones(len(f1)) if weights is None else np.ascontiguousarray(weights, dtype=float)
    R, t, f, e, it = compiled_sampson.refine(*_arrays(f1, f2, R, t), float(scale), w,
                                             _code(_LOSS, kind, "loss", LOSSES),
                                             _code(_METRIC, metric, "metric", METRICS), int(max_iter), float(tol))
    return R, t, float(f), e, int(it)


def widen_direction(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray, S: np.ndarray, A: np.ndarray,
                    g: np.ndarray, scale: float, weights=None, kind: str = "cauchy", metric: str = "angular",
                    probe: float = 2.0, max_factor: float = 1e4, steps: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(S', factors): the compiled kernel of local.covariance.profile_widened on the 5x5 (dtheta,
    dtau) covariance S at (R, t), with the cost's curvature A = J^T diag(w psi') J and half gradient
    g = J^T (w rho' e) there; the profile of this module's robust cost over the translation
    direction: min over R at fixed t, `steps` Gauss-Newton steps on the rotation from R (two reach
    it to ~0.1%, docs/accuracy.md)."""
    w = np.ones(len(f1)) if weights is None else np.ascontiguousarray(weights, dtype=float)
    c = np.ascontiguousarray
    return compiled_sampson.widen_direction(*_arrays(f1, f2, R, t), c(S, dtype=float), c(A, dtype=float),
                                            c(g, dtype=float), float(scale), w, _code(_LOSS, kind, "loss", LOSSES),
                                            _code(_METRIC, metric, "metric", METRICS), float(probe),
                                            float(max_factor), int(steps), 1e-6)


def distinct_starts(starts, tol_deg: float = 1e-3):
    """Starts whose essential matrix (up to sign) differs from every earlier one."""
    out, Es = [], []
    tol = 2.0 * math.sin(math.radians(tol_deg) / 2.0)
    for i, (R, t) in enumerate(starts):
        t = np.asarray(t, float) / linalg.norm(t)
        E = skew(t) @ np.asarray(R, float) / math.sqrt(2.0)
        if any(min(linalg.norm(E - F), linalg.norm(E + F)) < tol for F in Es):
            continue
        Es.append(E)
        out.append((i, np.asarray(R, float), t))
    return out


def refine_best(f1: np.ndarray, f2: np.ndarray, starts, scale: float, weights=None,
                kind: str = "cauchy", metric: str = "angular", max_iter: int = 30) -> SampsonFit | None:
    """Refine every distinct start (E up to sign) for SCREEN_ITERATIONS, continue the lowest robust
    geometric cost to convergence, then pick among its four symmetric solutions the one with most
    points in front of both cameras.
    None when there are fewer than MIN_PAIRS pairs or no start."""
    if len(f1) < MIN_PAIRS or not starts:
        return None
    best = None
    distinct = distinct_starts(starts, SAME_START_DEG)
    screen = max_iter if len(distinct) == 1 else min(SCREEN_ITERATIONS, max_iter)
    for i, R, t in distinct:
        R2, t2, f, e, it = refine(f1, f2, R, t, scale, weights, kind, metric, screen)
        if best is None or f < best[2]:
            best = (R2, t2, f, e, it, i)
    if screen < max_iter and best[4] >= screen:  # the best start, polished to convergence
        R2, t2, f, e, it = refine(f1, f2, best[0], best[1], scale, weights, kind, metric, max_iter - screen)
        best = (R2, t2, f, e, best[4] + it, best[5])
    R, t, f, e, it, i = best
    R, t, front = pick_cheirality(f1, f2, R, t)
    return SampsonFit(R, t, f, residuals(f1, f2, R, t, metric), it, i, front)


def pick_cheirality(f1, f2, R, t):
    """(R, t, count) of the symmetric solution (seed eq. 21) with most points in front of both cameras."""
    PR = reflect_about(t) @ R
    counts = [*cheirality_counts(f1, f2, R, t), *cheirality_counts(f1, f2, PR, t)]
    k = int(np.argmax(counts))
    Rk, tk = symmetric_candidates(R, t)[k]
    return Rk, tk, counts[k]
