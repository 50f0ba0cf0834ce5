"""Kneip-Lynen eigensolver (ICCV 2013) on the seed's 27x27 data matrix: the `8pt+eig` baseline."""
from __future__ import annotations

import numpy as np
import scipy.optimize

from relpose_ros.geometry.so3 import GENERATORS, exp_so3, project_so3


def m_matrix(C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """M(R) = sum w m m^T with m_ab = r^T C_ab r (seed eq. 1, supp. eq. 10)."""
    r = R.reshape(-1, order="F")
    return np.einsum("i,aibj,j->ab", r, C.reshape(3, 9, 3, 9), r)


def min_eig_translation(C: np.ndarray, R: np.ndarray) -> tuple[float, np.ndarray]:
    """(lambda_min(M(R)), t) with t its unit eigenvector (seed eq. 2)."""
    w, V = np.linalg.eigh(m_matrix(C, R))
    return float(w[0]), V[:, 0]


def eigensolver(C: np.ndarray, R0: np.ndarray, max_iter: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Minimize lambda_min(M(R)) over SO(3) from R0 (BFGS on a local chart)."""
    Cb = C.reshape(3, 9, 3, 9)

    def fun(wv):
        R = R0 @ exp_so3(wv)
        lam, t = min_eig_translation(C, R)
        r = R.reshape(-1, order="F")
        Ct = np.einsum("a,aibj,b->ij", t, Cb, t)  # d lam = 2 r^T Ct dr
        # dr/dw_k at wv ~ vec(R [e_k]x) (first order in the chart around the current point)
        J = np.stack([(R @ G).reshape(-1, order="F") for G in GENERATORS], axis=1)
        return lam, J.T @ (2.0 * Ct @ r)

    res = scipy.optimize.minimize(fun, np.zeros(3), jac=True, method="BFGS",
                                  options={"maxiter": max_iter, "gtol": 1e-14})
    R = project_so3(R0 @ exp_so3(res.x))
    return R, min_eig_translation(C, R)[1]
