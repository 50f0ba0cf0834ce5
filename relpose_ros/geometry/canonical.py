"""The symmetry group of the essential form, its canonical frame and the canonical point.

For rotations U, V the map (R, t) -> (U R V^T, U t) sends E = [t]x R to U E V^T, q = R^T t to V q,
so vec(E) -> (V (x) U) vec(E) (column-major vec) and the 16-variable lift z = [h, vec(E), t, q]
(certificate/essential16/form.py) to G z, G = blkdiag(1, V (x) U, U, V), orthogonal. Every family of redundant
constraints of that form is mapped into its own span by this congruence (E E^T - [t]x[t]x^T -> U (.) U^T,
E^T t -> V (.), cof(U E V^T) = U cof(E) V^T, ...). Choosing U = [b1, b2, t] (right-handed) and
V = R^T U maps the canonical point (R, t) = (I, e3) to (R, t), so both the local solver and the
certificate can work on the rotated data matrix C' = K^T C_E K, K = V (x) U, around a fixed point
where every Jacobian, null direction and stationarity solve is a constant.
"""
from __future__ import annotations

import numpy as np

from relpose_ros.geometry.so3 import GENERATORS, tangent_basis


def frame(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(U, V) with U e3 = t and U V^T = R (U, V rotations): U = [b1, t x b1, t]."""
    U = np.empty((3, 3))
    U[:, :2] = tangent_basis(t)
    U[:, 2] = t
    return U, R.T @ U


def kron_vu(U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """K = V (x) U (9x9): vec(U E V^T) = K vec(E) for column-major vec."""
    return (V[:, None, :, None] * U[None, :, None, :]).reshape(9, 9)


def to_canonical(CE: np.ndarray, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """C' = K^T C_E K: the data matrix seen from the canonical frame."""
    K = kron_vu(U, V)
    return K.T @ CE @ K


def act(M: np.ndarray, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """G M G^T for a 16x16 matrix M on the lift z = [h, vec(E), t, q]."""
    G = np.zeros((16, 16))
    G[0, 0] = 1.0
    G[1:10, 1:10] = kron_vu(U, V)
    G[10:13, 10:13] = U
    G[13:16, 13:16] = V
    return G @ M @ G.T


# ---------------------------------------------------------------- the canonical point (R, t) = (I, e3)
def _vec(M: np.ndarray) -> np.ndarray:
    return M.T.reshape(-1)  # column-major


_E3X = GENERATORS[2]
E0 = _vec(_E3X)  # e = vec([t]x R) at the canonical point
E0.setflags(write=False)
# d e / d(omega, delta) at the canonical point, for R = U exp(omega) V^T, t = U normalize(e3 + delta)
J0 = np.stack([_vec(_E3X @ G) for G in GENERATORS] + [_vec(GENERATORS[0]), _vec(GENERATORS[1])], axis=1)
J0.setflags(write=False)


def _second_derivatives() -> np.ndarray:
    """d^2 e / d(omega, delta)^2 at the canonical point, (9, 25) (exp = I + W + W^2/2 + ...,
    normalize(e3 + delta) = e3 + delta - |delta|^2 e3 / 2 + ...)."""
    T = np.zeros((5, 5, 9))
    for k in range(3):
        for m in range(3):
            T[k, m] = _vec(_E3X @ (0.5 * (GENERATORS[k] @ GENERATORS[m] + GENERATORS[m] @ GENERATORS[k])))
        for j in range(2):
            T[3 + j, k] = T[k, 3 + j] = _vec(GENERATORS[j] @ GENERATORS[k])
    T[3, 3] = T[4, 4] = -E0
    return np.ascontiguousarray(T.transpose(2, 0, 1)).reshape(9, 25)


T2 = _second_derivatives()
T2.setflags(write=False)
