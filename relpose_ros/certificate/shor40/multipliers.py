"""The certificate matrix S(rho, lam) of the seed's 40-variable form and multiplier polishing."""
from __future__ import annotations

import numpy as np

from relpose_ros.certificate.shor40.constraints import constraint_operator
from relpose_ros.certificate.shor40.lifting import HOMOG, N_Z, lift
from relpose_ros.geometry.essential import symmetric_candidates


def certificate_matrix(Q0: np.ndarray, rho: float, lam: np.ndarray) -> np.ndarray:
    """S = Q0 - rho E_yy + sum_k lam_k Q_k (seed eq. 14), symmetrized."""
    S = Q0 + (lam @ constraint_operator()).reshape(N_Z, N_Z)
    S[HOMOG, HOMOG] -= rho
    return 0.5 * (S + S.T)


def polish_multipliers(Q0: np.ndarray, lam: np.ndarray, R: np.ndarray, t: np.ndarray,
                       cost: float) -> np.ndarray:
    """Minimum-norm change of lam making S z_k = 0 for the 4 symmetric lifted solutions z_k with
    rho = cost (stationarity; at a tight optimum all four lie in the null space of S)."""
    ops = constraint_operator().reshape(-1, N_Z, N_Z)
    zs = [lift(Rk, tk) for Rk, tk in symmetric_candidates(R, t)]
    S = certificate_matrix(Q0, cost, lam)
    resid = np.concatenate([S @ z for z in zs])
    J = np.concatenate([np.einsum("kij,j->ik", ops, z) for z in zs])  # d(S z)/d lam
    return lam + np.linalg.lstsq(J, -resid, rcond=None)[0]
