"""A-posteriori optimality certificate anyone can recompute (GUIDE §3, seed §5.2.4).

For any multipliers (rho, lam), S = Q0 - rho E_yy + sum_k lam_k Q_k satisfies, on every feasible z~,
z~^T Q0 z~ = rho + z~^T S z~ >= rho + |z~|^2 min(0, lambda_min(S)). In the seed's 40-variable form
|z~|^2 = (1 + |t|^2)(1 + |r|^2) = 8 (supp. eq. 130), so rho + 8 min(0, lambda_min(S)) is a valid lower
bound on the global minimum whatever produced (rho, lam). We subtract a floating-point margin for
the eigenvalue computation (backward error n * eps * |S|_2) so the bound stays valid in floating point.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros.certificate.shor40.constraints import constraint_operator
from relpose_ros.geometry.so3 import symmetric_candidates
from relpose_ros.problem import HOMOG, N_Z, lift

SEED_NORM_SQ = 8.0


@dataclass(frozen=True)
class Certificate:
    """Everything needed to recompute the bound from the data: see verify_certificate()."""

    formulation: str  # "seed40": Q0 of supp. §4.1, constraints.independent_constraints()
    rho: float
    multipliers: np.ndarray
    min_eigenvalue: float  # lambda_min(S) as computed when the result was made
    weights: np.ndarray | None = None  # per-pair weights used in the objective (None: all 1)


def certificate_matrix(Q0: np.ndarray, rho: float, lam: np.ndarray) -> np.ndarray:
    """S(rho, lam) of the seed's 40x40 form."""
    S = Q0 + (lam @ constraint_operator()).reshape(N_Z, N_Z)
    S[HOMOG, HOMOG] -= rho
    return 0.5 * (S + S.T)


def bound_from_multipliers(Q0: np.ndarray, rho: float, lam: np.ndarray,
                           norm_sq: float = SEED_NORM_SQ) -> tuple[float, float]:
    """(lower_bound, lambda_min(S)): rho + norm_sq * min(0, lambda_min) minus a rounding margin."""
    S = certificate_matrix(Q0, rho, lam)
    ev = np.linalg.eigvalsh(S)
    margin = S.shape[0] * np.finfo(float).eps * max(abs(ev[0]), abs(ev[-1]))
    lmin = float(ev[0])
    return float(rho + norm_sq * (min(0.0, lmin) - margin)), lmin


def polish_multipliers(Q0: np.ndarray, lam: np.ndarray, R: np.ndarray, t: np.ndarray,
                       cost: float) -> np.ndarray:
    """Minimum-norm change of lam making S z_k = 0 for the 4 symmetric lifted solutions z_k with
    rho = cost (stationarity; at a tight optimum all four lie in the null space of S)."""
    ops = constraint_operator().reshape(-1, N_Z, N_Z)
    zs = [lift(Rk, tk) for Rk, tk in symmetric_candidates(R, t)]
    S = certificate_matrix(Q0, cost, lam)
    resid = np.concatenate([S @ z for z in zs])
    J = np.concatenate([np.einsum("kij,j->ik", ops, z) for z in zs])  # d(S z)/d lam
    dlam = np.linalg.lstsq(J, -resid, rcond=None)[0]
    return lam + dlam


def is_certified(cost: float, lower_bound: float, abs_tol: float, rel_tol: float) -> bool:
    """gap <= max(abs_tol, rel_tol * cost) (GUIDE §3)."""
    return bool(np.isfinite(lower_bound) and cost - lower_bound <= max(abs_tol, rel_tol * abs(cost)))

