"""Problem data: input validation, the 27x27 data matrix C and the 40x40 objective Q0.

Variable ordering (supp. §4, eq. 24-25): z~ = vec(X~) = t~ (x) r~ with t~ = [1; t], r~ = [1; vec(R)]
(column-major vec), so z~[10 a + b] = t~_a r~_b, z~[0] = 1, z~[1:10] = r, z~[10 a] = t_a and the
remaining 27 entries are x = vec(X), X = r t^T (seed eq. 5-6).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from relpose_ros.geometry.so3 import cross_rows

MIN_PAIRS = 8  # below this the 8-point baseline and the relaxation are underdetermined in general
WEIGHT_RANGE = (1e-100, 1e100)  # outside it, squares in norms and the noise floor under-/overflow
N_Z = 40
HOMOG = 0  # index of the homogeneous entry of z~


def z_index(a: int, b: int) -> int:
    """Index in z~ of t~_a * r~_b (a in 0..3, b in 0..9)."""
    return 10 * a + b


R_IDX = np.arange(1, 10)
T_IDX = np.array([10, 20, 30])
X_IDX = np.array([z_index(a, b) for a in range(1, 4) for b in range(1, 10)])  # = vec(X), X = r t^T


@dataclass(frozen=True)
class Problem:
    """Validated bearing pairs (unit rows) and weights."""

    f1: np.ndarray
    f2: np.ndarray
    weights: np.ndarray

    @cached_property
    def weight_unit(self) -> float:
        """The smallest positive weight (1 if none): the unit of abs_tol and of the degeneracy
        tests' noise floor. Rescaling all weights rescales it; no heavy weight can loosen it."""
        pos = self.weights[self.weights > 0]
        return float(pos.min()) if pos.size else 1.0

    @property
    def num_pairs(self) -> int:
        return self.f1.shape[0]

    @cached_property
    def essential_data(self) -> np.ndarray:
        """C_E (9x9) of essential_form.essential_data_matrix, built once per problem (O(N))."""
        from relpose_ros.certificate.essential16.form import essential_data_matrix

        return essential_data_matrix(self.f1, self.f2, self.weights)


def validate_bearings(f1, f2, weights=None) -> Problem:
    """Check shapes and values, normalize rows; raise ValueError with the reason."""
    if any(np.iscomplexobj(a) for a in (f1, f2, weights) if a is not None):
        raise ValueError("bearing vectors and weights must be real (got complex values)")
    f1 = np.asarray(f1, dtype=float)
    f2 = np.asarray(f2, dtype=float)
    if f1.ndim != 2 or f1.shape[1] != 3:
        raise ValueError(f"f1 must have shape (N, 3), got {f1.shape}")
    if f2.ndim != 2 or f2.shape[1] != 3:
        raise ValueError(f"f2 must have shape (N, 3), got {f2.shape}")
    if f1.shape[0] != f2.shape[0]:
        raise ValueError(f"f1 and f2 have different lengths ({f1.shape[0]} vs {f2.shape[0]})")
    if not (np.all(np.isfinite(f1)) and np.all(np.isfinite(f2))):
        raise ValueError("bearing vectors contain NaN or inf")
    s1, s2 = _row_scale(f1), _row_scale(f2)
    f1, f2 = f1 / s1[:, None], f2 / s2[:, None]  # norms of ~1e154 and above would overflow
    n1 = np.linalg.norm(f1, axis=1)
    n2 = np.linalg.norm(f2, axis=1)
    if np.any(n1 * s1 < 1e-12) or np.any(n2 * s2 < 1e-12):
        raise ValueError("bearing vectors contain zero vectors")
    if weights is None:
        w = np.ones(f1.shape[0])
    else:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape[0] != f1.shape[0]:
            raise ValueError(f"weights has length {w.shape[0]}, expected {f1.shape[0]}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        pos = w[w > 0]
        if pos.size and (pos.min() < WEIGHT_RANGE[0] or pos.max() > WEIGHT_RANGE[1]):
            raise ValueError(f"positive weights must lie in [{WEIGHT_RANGE[0]:g}, {WEIGHT_RANGE[1]:g}] "
                             f"(got {pos.min():.3g} .. {pos.max():.3g}; rescale them)")
    return Problem(f1 / n1[:, None], f2 / n2[:, None], w)


def _row_scale(f: np.ndarray) -> np.ndarray:
    """Largest |component| of each row (1 for zero rows)."""
    s = np.max(np.abs(f), axis=1, initial=0.0)
    return np.where(s > 0, s, 1.0)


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


def cost(C: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    """f(R, t) = x^T C x with x = vec(R) (x) t-block ordering of X = r t^T (seed eq. 7)."""
    x = np.kron(t, R.reshape(-1, order="F"))
    return float(x @ C @ x)


def cost_direct(problem: Problem, R: np.ndarray, t: np.ndarray) -> float:
    """sum_i w_i (t . (f1_i x R f2_i))^2 computed from the bearings (seed eq. 3, supp. eq. 89)."""
    m = cross_rows(problem.f1, problem.f2 @ R.T)
    return float(problem.weights @ (m @ t) ** 2)
