"""The seed's lifted variables and data: z~ = t~ (x) r~, the 27x27 data matrix C, the 40x40 Q0.

Variable ordering (supp. §4, eq. 24-25): z~ = vec(X~) = t~ (x) r~ with t~ = [1; t], r~ = [1; vec(R)]
(column-major vec), so z~[10 a + b] = t~_a r~_b, z~[0] = 1, z~[1:10] = r, z~[10 a] = t_a and the
remaining 27 entries are x = vec(X), X = r t^T (seed eq. 5-6).
"""
from __future__ import annotations

import numpy as np

from relpose_ros.problem import Problem

N_Z = 40
HOMOG = 0  # index of the homogeneous entry of z~
NORM_SQ = 8.0  # |z~|^2 = (1 + |t|^2)(1 + |r|^2) on every feasible point (supp. eq. 130)


def z_index(a: int, b: int) -> int:
    """Index in z~ of t~_a * r~_b (a in 0..3, b in 0..9)."""
    return 10 * a + b


R_IDX = np.arange(1, 10)
T_IDX = np.array([10, 20, 30])
X_IDX = np.array([z_index(a, b) for a in range(1, 4) for b in range(1, 10)])  # = vec(X), X = r t^T


def residual_rows(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Rows a_i (N x 27) with a_i . vec(r t^T) = t . (f1_i x R f2_i) (seed eq. 89, supp. eq. 9-10).

    t.(f x R f') = sum_a t_a r . (f' (x) (e_a x f)), so block a of a_i is f' (x) (e_a x f).
    """
    eye = np.eye(3)
    blocks = []
    for a in range(3):
        ea_x_f = np.cross(eye[a][None, :], f1)  # (N, 3)
        blocks.append(np.einsum("ni,nj->nij", f2, ea_x_f).reshape(-1, 9))  # f' (x) v: index 3i + j
    return np.concatenate(blocks, axis=1)


def data_matrix(problem: Problem) -> np.ndarray:
    """C (27x27) with cost = vec(X)^T C vec(X) (supp. eq. 17-18); O(N) vectorized."""
    A = residual_rows(problem.f1, problem.f2)
    C = (A * problem.weights[:, None]).T @ A
    return 0.5 * (C + C.T)


def objective_matrix(C: np.ndarray) -> np.ndarray:
    """Q0 (40x40): C on the (x, x) block, zero elsewhere (supp. §4.1)."""
    Q0 = np.zeros((N_Z, N_Z))
    Q0[np.ix_(X_IDX, X_IDX)] = C
    return Q0


def lift(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """z~ = [1; t] (x) [1; vec(R)] (supp. eq. 25)."""
    return np.kron(np.concatenate([[1.0], t]), np.concatenate([[1.0], R.reshape(-1, order="F")]))
