"""The a-posteriori bound and the certification test, shared by every formulation (seed §5.2.4).

For ANY multipliers (rho, lam), S = Q0 - rho E_hh + sum_k lam_k A_k satisfies, on every feasible z,
z^T Q0 z = rho + z^T S z >= rho + |z|^2 min(0, lambda_min(S)). |z|^2 is a constant of the
formulation on its feasible set (8 for the seed's 40 variables, 5 for the 16-variable essential
form), so rho + |z|^2 min(0, lambda_min(S)) is a valid lower bound on the global minimum whatever
produced (rho, lam). A floating-point margin (eigenvalue backward error n eps |S|_2) keeps it valid
in floating point.
"""
from __future__ import annotations

import math

import numpy as np

DEFAULT_ABS_TOL = 1e-9  # the seed's tolerance (Alg. 1 step 10), per unit weight
DEFAULT_REL_TOL = 1e-6  # never looser than 1e-3 (that would not be a certificate)
MAX_ABS_TOL = 1e-6  # per unit weight; looser would certify poses far above the optimum at low cost
MAX_REL_TOL = 1e-3
_EPS = float(np.finfo(float).eps)


def lower_bound(rho: float, eigenvalues: np.ndarray, norm_sq: float) -> float:
    """rho + norm_sq (min(0, lambda_min(S)) - margin), eigenvalues ascending."""
    ev0, evn = float(eigenvalues[0]), float(eigenvalues[-1])
    margin = len(eigenvalues) * _EPS * max(abs(ev0), abs(evn))
    return float(rho + norm_sq * (min(0.0, ev0) - margin))


def is_certified(cost: float, lower_bound: float | None, abs_tol: float = DEFAULT_ABS_TOL,
                 rel_tol: float = DEFAULT_REL_TOL) -> bool:
    """gap = cost - lower_bound <= max(abs_tol, rel_tol * cost) (abs_tol in the cost's units)."""
    if lower_bound is None or not math.isfinite(lower_bound) or not math.isfinite(cost):
        return False
    return bool(cost - lower_bound <= max(abs_tol, rel_tol * abs(cost)))


def check_tolerances(abs_tol: float, rel_tol: float) -> None:
    """ValueError unless 0 <= abs_tol <= MAX_ABS_TOL and 0 < rel_tol <= MAX_REL_TOL."""
    ok = isinstance(abs_tol, (int, float)) and isinstance(rel_tol, (int, float))
    if not ok or not 0 < rel_tol <= MAX_REL_TOL or not 0 <= abs_tol <= MAX_ABS_TOL:
        raise ValueError(f"rel_tol must be in (0, {MAX_REL_TOL:g}] and abs_tol in [0, {MAX_ABS_TOL:g}]")
