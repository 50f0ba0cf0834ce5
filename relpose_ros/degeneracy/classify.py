"""Degenerate configurations: pure rotation and several distinct global minima (ROS-free, numpy).

Pure rotation (seed §6, last remark): with no parallax every t fits, the 4 symmetric solutions
(seed eq. 21) collapse in pairs and the cheirality vote is a coin toss. We test whether the
rotation-only model f1_i ~ R f2_i explains the data as well as the epipolar model does, in
noise units estimated from the epipolar fit itself:

    F = [S_rot / (2 (2n - 3))] / [S_epi / (n - 5)],
    S_rot = sum_i w_i |f1_i - R_o f2_i|^2     (2 tangent dof per pair, variance 2 sigma^2 each,
                                                R_o the Kabsch minimizer: 3 fitted dof)
    S_epi = sum_i w_i e_i(R*, t*)^2             (angular Sampson error, 1 dof, variance sigma^2,
                                                5 fitted dof)

Under pure rotation and isotropic bearing noise F ~ F(2n-3, n-5) (approximately); parallax p adds
about p^2 / (4 sigma^2). We flag "pure_rotation" when F is below the (1 - alpha) quantile: the data
cannot distinguish the motion from a rotation. info["m_eig_ratio"] = lambda_2/lambda_1 of M(R*)
(seed eq. 1) is reported but not used: measured at n = 10 it overlaps between pure rotation
(median 15, 95%: 56) and generic motion (min 12.8), while the F test flags 98% of pure rotations
at n = 10 and 100% at n >= 30, and 1/60 generic default-config instances (whose translation
direction, re-drawn over noise, errs by 27 deg median: it is indeed not determined).

Rotation-only estimate: R_o = argmin_R sum_i w_i |f1_i - R f2_i|^2 over SO(3), the weighted
orthogonal Procrustes problem, solved exactly by one SVD (Kabsch/Umeyama with the det fix). It is
globally optimal by construction for that chordal cost; it carries no dual certificate and none is
claimed for t.

Ambiguity: (a) n <= 5 pairs (the 5-point problem has up to 10 exact solutions); (b) the SDP moment
matrix has rank > 4 counting eigenvalues above RANK_TOL of the largest (a tight solution with the 4
symmetric minima has rank <= 4, supp. eq. 105; an interior-point solution mixes all global minima);
(c) a plane explains the data (same F test with a homography, 8 dof) and its twofold decomposition
gives a second physically valid (R, t) whose refined cost is statistically equal to the optimum.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.stats

from relpose_ros import linalg as small_linalg
from relpose_ros.certificate.essential16.dual import NULL_TOL  # the threshold of certificate_null_dim too
from relpose_ros.geometry.so3 import cheirality_count, project_so3, rotation_angle_deg, skew, symmetric_candidates
from relpose_ros.problem import Problem, cost_direct

ALPHA = 1e-2  # significance of the parallax / plane tests
PURE_ROTATION_F_CAP = 10.0  # binds only below n = 10 (99% quantile 27 at n = 8, 9.7 at n = 10)
SIGMA_FLOOR = 1e-9  # rad: noise floor so noise-free data does not divide by zero
MAX_MOMENT_RANK = 4
RANK_TOL = 5e-2  # relative eigenvalue threshold on the SDP moment matrix. Measured: synthetic generic
#  tight solutions <= 1e-5; real TUM fr1_xyz pairs with a unique minimum (next distinct local minimum
#  at >= 6.5x the optimal cost, multi-start LM) up to 9.5e-3; noise-free planar, two exact minima: 0.34.
#  Smaller eigenvalues are interior-point residue, not a second minimum (1e-4 flagged 6/32 TUM pairs).


@dataclass(frozen=True)
class Degeneracy:
    """Outcome of classify(): status None means "generic" (keep the solver's status)."""

    status: str | None
    R: np.ndarray | None = None  # rotation to report instead (pure rotation)
    t: np.ndarray | None = None
    info: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------------ residuals
def sampson_angular(f1: np.ndarray, f2: np.ndarray, E: np.ndarray) -> np.ndarray:
    """First-order angular error (rad) of f1^T E f2 = 0 over both bearings' tangent planes.

    e_i = |r_i| / sqrt(|P1 E f2|^2 + |P2 E^T f1|^2), r_i = f1^T E f2, P = I - f f^T. With
    tangent-plane noise sigma per axis on each bearing, e_i ~ N(0, sigma^2) to first order.
    """
    Ef2 = f2 @ E.T
    Etf1 = f1 @ E
    r = np.einsum("ij,ij->i", f1, Ef2)
    g1 = Ef2 - r[:, None] * f1
    g2 = Etf1 - r[:, None] * f2
    den = np.einsum("ij,ij->i", g1, g1) + np.einsum("ij,ij->i", g2, g2)
    return np.abs(r) / np.sqrt(np.maximum(den, 1e-300))


def essential(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """E = [t]x R, f1^T E f2 = -t . (f1 x R f2) (GUIDE §1)."""
    return skew(t) @ R


def kabsch(f1: np.ndarray, f2: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Global minimizer of sum w |f1 - R f2|^2 over SO(3) (closed form, orthogonal Procrustes)."""
    return project_so3((f1 * w[:, None]).T @ f2)


def rotation_residual_sq(f1, f2, R) -> np.ndarray:
    d = f1 - f2 @ R.T
    return np.einsum("ij,ij->i", d, d)


# ------------------------------------------------------------------------------------ tests
@lru_cache(maxsize=4096)
def f_quantile(p: float, d1: int, d2: int) -> float:
    return float(scipy.stats.f.ppf(p, d1, d2))


def _f_ratio(s_model: float, dof_model: float, s_epi: float, dof_epi: float, w_unit: float) -> float:
    """Per-dof ratio of two weighted costs; the noise floor is per unit weight (Problem.weight_unit)."""
    if dof_model <= 0 or dof_epi <= 0:
        return float("nan")
    return (s_model / dof_model) / max(s_epi / dof_epi, w_unit * SIGMA_FLOOR**2)


def parallax_test(problem: Problem, R: np.ndarray, t: np.ndarray, alpha: float = ALPHA) -> dict:
    """F statistic of the rotation-only model against the epipolar fit (module docstring)."""
    f1, f2, w = _positive(problem)
    n = w.shape[0]
    R_o = kabsch(f1, f2, w)
    s_rot = float(w @ rotation_residual_sq(f1, f2, R_o))
    s_epi = float(w @ sampson_angular(f1, f2, essential(R, t)) ** 2)
    F = _f_ratio(s_rot, 2.0 * (2 * n - 3), s_epi, n - 5, problem.weight_unit)
    # capped: with few pairs the noise estimate has n - 5 dof and the 99% quantile explodes (27 at
    # n = 8), which flagged 13% of the seed's sigma=2 px, N=8 instances. Measured (300 seeded
    # instances each, scripts/bench_pure_rotation_flag.py): cap 10 certifies 2.7% of pure rotations
    # at N = 10 with a (meaningless) t, cap 5 did 11.7%; generic motion flagged 1.0% at the seed
    # default either way, 8.0% (cap 10) vs 6.7% (cap 5) at 2 px, N = 8. A missed pure rotation
    # returns a meaningless t, so we err towards flagging.
    q = min(f_quantile(1 - alpha, 2 * n - 3, n - 5), PURE_ROTATION_F_CAP) if n > 5 else float("nan")
    ev = small_linalg.eigvalsh(_m_of(problem, R))
    ratio = float(ev[1] / max(ev[0], 1e-300))  # lambda_2 / lambda_1 of M(R*) (seed eq. 1-2)
    return {"R_rot": R_o, "rotation_only_cost": s_rot, "epipolar_sampson_cost": s_epi,
            "parallax_F": F, "parallax_F_threshold": q, "m_eig_ratio": ratio,
            "pure_rotation": bool(F <= q)}


_SWAP = np.arange(9).reshape(3, 3).T.reshape(-1)  # index of f2_b f1_a in C_E for f1_a f2_b


def homography_dlt(CE: np.ndarray) -> np.ndarray:
    """H with f1 ~ H f2 (weighted DLT on unit bearings, rows of f1 x (H f2) = 0) from the 9x9 normal
    matrix sum_i w_i [f1_i]x^T [f1_i]x (x) f2_i f2_i^T = I (x) G2 - sum w (f1 (x) f2)(f1 (x) f2)^T,
    G2 = sum w f2 f2^T. Both come from the essential data matrix C_E = sum w (f2 (x) f1)(f2 (x) f1)^T:
    the second term is C_E with the Kronecker factors swapped, G2 its partial trace over f1 (|f1| = 1).
    O(1) given C_E."""
    B2 = CE[np.ix_(_SWAP, _SWAP)]
    G2 = np.einsum("ajbj->ab", CE.reshape(3, 3, 3, 3))
    A = -B2
    for k in range(3):
        A[3 * k:3 * k + 3, 3 * k:3 * k + 3] += G2  # I (x) G2
    return small_linalg.eigh(A)[1][:, 0].reshape(3, 3)


def homography_cost(f1, f2, w, H) -> float:
    """sum w |f1 - normalize(H f2)|^2 with the sign of H f2 aligned to f1."""
    g = f2 @ H.T
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    g *= np.sign(np.einsum("ij,ij->i", g, f1))[:, None]
    return float(w @ rotation_residual_sq(f1, g, np.eye(3)))


def planar_test(problem: Problem, s_epi: float, alpha: float = ALPHA) -> dict:
    """Same F test with a homography (8 fitted dof)."""
    f1, f2, w = _positive(problem)
    n = w.shape[0]
    if n < 9:
        return {"planar": False}
    H = homography_dlt(problem.essential_data)
    F = _f_ratio(homography_cost(f1, f2, w, H), 2.0 * (2 * n - 8), s_epi, n - 5, problem.weight_unit)
    q = f_quantile(1 - alpha, 2 * n - 8, n - 5)
    return {"H": H, "planar_F": F, "planar_F_threshold": q, "planar": bool(F <= q)}


def second_minimum(problem: Problem, R: np.ndarray, t: np.ndarray, H: np.ndarray,
                   alpha: float = ALPHA) -> dict:
    """Refine the homography decompositions; report a distinct physically valid near-tie."""
    import cv2

    from relpose_ros.local.lm import refine_lm_essential

    f0 = cost_direct(problem, R, t)
    n = problem.num_pairs
    front0 = cheirality_count(problem.f1, problem.f2, R, t)
    tol = f0 * f_quantile(1 - alpha, n - 5, n - 5) + 1e-15
    _, Rs, ts, _ = cv2.decomposeHomographyMat(H / np.cbrt(np.linalg.det(H) or 1.0), np.eye(3))
    best = None
    for Rh, th in zip(Rs, ts):
        th = th.ravel()
        if np.linalg.norm(th) < 1e-12:
            continue
        R2, t2, _ = refine_lm_essential(problem.essential_data, Rh, th)  # X1 = Rh X2 + th d
        if min(rotation_angle_deg(Rk, R2) for Rk, _ in symmetric_candidates(R, t)) < 1.0:
            continue  # the same minimum (or one of its symmetric copies)
        f2c = cost_direct(problem, R2, t2)
        front = max(cheirality_count(problem.f1, problem.f2, Rk, tk)
                    for Rk, tk in symmetric_candidates(R2, t2))
        if f2c <= tol and front >= 0.9 * front0 and (best is None or f2c < best[0]):
            best = (f2c, R2, t2)
    return {"second_minimum_cost": None if best is None else best[0], "ambiguous": best is not None}


# ------------------------------------------------------------------------------------ entry point
def classify(problem: Problem, C: np.ndarray, R: np.ndarray, t: np.ndarray, moment_rank=None,
             alpha: float = ALPHA) -> Degeneracy:
    """Pure rotation first (its rotation is well determined), then ambiguity; else generic."""
    n = int(np.sum(problem.weights > 0))
    if n <= 5:
        return Degeneracy("ambiguous", info={"degeneracy": f"{n} pairs <= 5: up to 10 exact solutions"})
    par = parallax_test(problem, R, t, alpha)
    info = {k: v for k, v in par.items() if k != "R_rot"}
    if par["pure_rotation"]:
        R_o = par["R_rot"]
        info.update(degeneracy="pure rotation: rotation-only model explains the data",
                    rotation_globally_optimal="Kabsch minimizer of sum w |f1 - R f2|^2 (closed form)",
                    translation_observable=False)
        _, V = np.linalg.eigh(_m_of(problem, R_o))
        return Degeneracy("pure_rotation", R_o, V[:, 0], info)
    if moment_rank is not None and moment_rank > MAX_MOMENT_RANK:
        info["degeneracy"] = f"moment matrix rank {moment_rank} > {MAX_MOMENT_RANK}"
        return Degeneracy("ambiguous", info=info)
    pl = planar_test(problem, par["epipolar_sampson_cost"], alpha)
    info.update({k: v for k, v in pl.items() if k != "H"})
    if pl["planar"]:
        sm = second_minimum(problem, R, t, pl["H"], alpha)
        info.update(sm)
        if sm["ambiguous"]:
            info["degeneracy"] = "planar scene: second physically valid global minimum"
            return Degeneracy("ambiguous", info=info)
    return Degeneracy(None, info=info)


def moment_rank(info: dict):
    """Rank of the SDP moment matrix from info["moment_eigenvalues"] (top 6, descending), else None.
    Information only: an inaccurate IPM return (Clarabel "AlmostSolved") shows the same 1e-4
    eigenvalues as a true twofold solution, so apply() uses certificate_solution_rank() instead."""
    ev = info.get("moment_eigenvalues")
    if not ev:
        return info.get("moment_rank")
    ev = np.asarray(ev, float)
    return int(np.sum(ev > RANK_TOL * ev[0]))


def certificate_solution_rank(problem: Problem, C: np.ndarray, res):
    """Dimension of the certified optimal face, from the certificate matrix S (None if uncertified).

    Every global minimizer z satisfies z^T S z = 0 with S PSD, so it lies in null(S). At a unique
    optimum null(S) is spanned by the 4 symmetric solutions (seed eq. 21): dimension 4 in the seed's
    40-variable form, 3 in the 16-variable form (the 4 lifts span 3 dimensions there). A larger
    numerical null space means the certificate cannot exclude other global minima. Returned in the
    seed's units (4 = unique up to symmetry), so classify()'s rank test applies unchanged.
    """
    cert = res.certificate
    if cert is None or not res.certified:
        return None
    from relpose_ros.certificate.bound import certificate_matrix
    from relpose_ros.certificate.essential16.form import objective
    from relpose_ros.certificate.essential16.dual import certificate_eigenvalues
    from relpose_ros.problem import objective_matrix

    if cert.formulation == "essential16" and "certificate_null_dim" in res.info:
        return int(res.info["certificate_null_dim"]) + 1  # computed by fast_certificate from this S
    if cert.formulation == "essential16":
        ev = certificate_eigenvalues(objective(problem.essential_data), cert.rho, np.asarray(cert.multipliers))
        return int(np.sum(ev <= NULL_TOL * ev[-1])) + 1
    S = certificate_matrix(objective_matrix(_seed_data(problem, C)), cert.rho, np.asarray(cert.multipliers))
    ev = np.linalg.eigvalsh(0.5 * (S + S.T))
    return int(np.sum(ev <= NULL_TOL * ev[-1]))


def _positive(problem: Problem):
    """(f1, f2, w) of the pairs with positive weight (no copies when all are)."""
    w = problem.weights
    if w.min() > 0:
        return problem.f1, problem.f2, w
    keep = w > 0
    return problem.f1[keep], problem.f2[keep], w[keep]


def _seed_data(problem: Problem, C):
    """The seed's 27x27 data matrix, built here only when the caller (the fast path) did not."""
    from relpose_ros.problem import data_matrix

    return data_matrix(problem) if C is None else C


def _m_of(problem: Problem, R: np.ndarray) -> np.ndarray:
    """M(R) = sum w m m^T, m_i = f1_i x R f2_i (seed eq. 1), as L^T C_E L: vec([t]x R) = L t with
    L = -[[r_1]x; [r_2]x; [r_3]x] (r_c the columns of R), and t^T M t = e^T C_E e. O(1) given C_E."""
    L = -np.concatenate([skew(R[:, c]) for c in range(3)])
    return L.T @ problem.essential_data @ L


def apply(problem: Problem, C: np.ndarray | None, res):
    """Re-label a solver result (core._result): never certified when degenerate (GUIDE §2 statuses).

    pure_rotation: R is replaced by the Kabsch rotation, t (unobservable) by the least-squares unit
    vector for it; the certificate is kept (it still bounds the epipolar cost) but certified=False.
    ambiguous: (R, t) kept, certified=False.
    """
    import dataclasses

    if res.R is None or res.status in ("insufficient_data", "invalid_input", "solver_failure"):
        return res
    d = classify(problem, C, res.R, res.t, certificate_solution_rank(problem, C, res))
    info = dict(res.info, **d.info)
    if d.status is None:
        return dataclasses.replace(res, info=info)
    if d.status == "ambiguous":
        return dataclasses.replace(res, certified=False, status="ambiguous", info=info)
    f = cost_direct(problem, d.R, d.t)
    gap = None if res.lower_bound is None else f - res.lower_bound
    return dataclasses.replace(res, R=d.R, t=d.t, cost=f, gap=gap, certified=False,
                               status="pure_rotation", candidates=tuple(symmetric_candidates(d.R, d.t)),
                               info=info)
