"""LAPACK called directly for the 3x3 to 16x16 decompositions of the fast path, and scalings.

At these sizes numpy.linalg's wrappers (type dispatch, error-state contexts) cost more than the
decomposition itself (docs/bench_fast.md). Same routines numpy uses
(gesdd, syevd, posv); failures raise numpy.linalg.LinAlgError like numpy does.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack


def _check(info: int, name: str) -> None:
    if info != 0:
        raise np.linalg.LinAlgError(f"LAPACK {name} failed (info {info})")


def svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, s, Vt), s descending, as numpy.linalg.svd(A)."""
    U, s, Vt, info = lapack.dgesdd(A)
    _check(info, "dgesdd")
    return U, s, Vt


def pinv(A: np.ndarray, rcond: float = 1e-15) -> np.ndarray:
    """Moore-Penrose pseudo-inverse as numpy.linalg.pinv(A) (thin SVD, singular values below
    rcond x the largest discarded, the same products in the same order)."""
    U, s, Vt, info = lapack.dgesdd(A, full_matrices=0)
    _check(info, "dgesdd")
    large = s > rcond * s.max(initial=0.0)
    inv = np.zeros_like(s)
    inv[large] = 1.0 / s[large]
    return Vt.T @ (inv[:, None] * U.T)


def eigh(A: np.ndarray, lower: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(w ascending, V) of a symmetric matrix (its upper triangle is read; lower=True: the lower one,
    as numpy.linalg.eigh)."""
    w, V, info = lapack.dsyevd(A, lower=int(lower))
    _check(info, "dsyevd")
    return w, V


def eigvalsh(A: np.ndarray, lower: bool = False) -> np.ndarray:
    """Eigenvalues (ascending) of a symmetric matrix (its upper triangle is read; lower=True: the
    lower one, as numpy.linalg.eigvalsh)."""
    w, _, info = lapack.dsyevd(A, compute_v=0, lower=int(lower))
    _check(info, "dsyevd")
    return w


def spd_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """(A^-1 b, True) by Cholesky, or (undefined, False) when A is not positive definite."""
    _, x, info = lapack.dposv(A, b)
    return x, info == 0


def norm(x: np.ndarray) -> float:
    """Euclidean (vector) or Frobenius (matrix) norm, the same dot product as numpy.linalg.norm(x)."""
    v = np.ravel(x)
    return math.sqrt(float(v @ v))


def det3(A: np.ndarray) -> float:
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def trace_scale(M: np.ndarray) -> float:
    """1 / trace(M) (1 for a zero matrix): the scaling that makes a PSD data matrix O(1)."""
    tr = float(np.trace(M))
    return 1.0 / tr if tr > 1e-300 else 1.0
