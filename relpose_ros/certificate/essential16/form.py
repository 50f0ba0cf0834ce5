"""A 16-variable QCQP of the same objective, for the fast certificate.

Variables z = [h, vec(E), t, q] (h homogeneous, E = [t]x R column-major, t in S^2, q = R^T t),
as in the redundant essential-matrix form of Garcia-Salguero, Briales, Gonzalez-Jimenez (JMIV 2022).
On feasible points f1^T E f2 = -t . (f1 x R f2), so e^T C_E e equals the seed's cost (seed eq. 3).
Redundant constraints, all vanishing on {E = [t]x R, |t| = 1, q = R^T t}:
  E E^T = [t]x[t]x^T (6),  E^T E = [q]x[q]x^T (6),  |t|^2 = h^2,  |q|^2 = h^2,
  E^T t = 0 (3),  E q = 0 (3),  cof(E) = t q^T (9).
Every feasible z has |z|^2 = 1 + |E|^2 + |t|^2 + |q|^2 = 1 + 2 + 1 + 1 = 5.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from relpose_ros.geometry.essential import essential

N_E = 16
H = 0
NORM_SQ = 5.0


def e_idx(r: int, c: int) -> int:
    return 1 + 3 * c + r


T = (10, 11, 12)
Q = (13, 14, 15)


class _Form:
    def __init__(self):
        self.M = np.zeros((N_E, N_E))

    def add(self, i: int, j: int, coef: float) -> _Form:
        self.M[i, j] += 0.5 * coef
        self.M[j, i] += 0.5 * coef
        return self


def _gram_constraints(rows: bool, v: tuple) -> list[np.ndarray]:
    """E E^T = [v]x[v]x^T (rows=True, v=t) or E^T E = [v]x[v]x^T (rows=False, v=q)."""
    out = []
    for a in range(3):
        for b in range(a, 3):
            f = _Form()
            for c in range(3):
                i, j = (e_idx(a, c), e_idx(b, c)) if rows else (e_idx(c, a), e_idx(c, b))
                f.add(i, j, 1.0)
            if a == b:
                for k in range(3):
                    f.add(v[k], v[k], -1.0)
            f.add(v[a], v[b], 1.0)
            out.append(f.M)
    return out


@lru_cache(maxsize=1)
def constraints() -> np.ndarray:
    """(29, 16, 16) constraint matrices (each z^T A z = 0 on the feasible set)."""
    mats = _gram_constraints(True, T) + _gram_constraints(False, Q)
    for v in (T, Q):
        f = _Form().add(H, H, -1.0)
        for k in range(3):
            f.add(v[k], v[k], 1.0)
        mats.append(f.M)
    for c in range(3):  # E^T t = 0
        f = _Form()
        for r in range(3):
            f.add(e_idx(r, c), T[r], 1.0)
        mats.append(f.M)
    for r in range(3):  # E q = 0
        f = _Form()
        for c in range(3):
            f.add(e_idx(r, c), Q[c], 1.0)
        mats.append(f.M)
    for i in range(3):  # cof(E) = t q^T
        for j in range(3):
            i1, i2, j1, j2 = (i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3
            f = _Form().add(e_idx(i1, j1), e_idx(i2, j2), 1.0).add(e_idx(i2, j1), e_idx(i1, j2), -1.0)
            f.add(T[i], Q[j], -1.0)
            mats.append(f.M)
    out = np.stack(mats)
    out.setflags(write=False)
    return out


def objective(CE: np.ndarray) -> np.ndarray:
    """Q0 (16x16): C_E on the vec(E) block."""
    Q0 = np.zeros((N_E, N_E))
    Q0[1:10, 1:10] = CE
    return Q0


def certificate_matrix(Q0: np.ndarray, rho: float, lam: np.ndarray) -> np.ndarray:
    """S = Q0 - rho E_00 + sum_k lam_k A_k, symmetrized."""
    S = Q0 + np.tensordot(lam, constraints(), 1)
    S[0, 0] -= rho
    return 0.5 * (S + S.T)


def lift(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """z = [1, vec([t]x R), t, R^T t]."""
    E = essential(R, t)
    return np.concatenate([[1.0], E.reshape(-1, order="F"), t, R.T @ t])
