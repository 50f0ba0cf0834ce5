"""The problem: validated bearing pairs with weights, and its O(N) data matrix C_E.

Every solver works on Problem: f1, f2 unit rows (camera 1, camera 2), weights w >= 0, and
C_E = sum_i w_i (f2_i (x) f1_i)(f2_i (x) f1_i)^T (9x9), with which f1^T E f2 = (f2 (x) f1) . vec(E)
(column-major vec) and the seed's objective (eq. 3) at E = [t]x R is vec(E)^T C_E vec(E).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from relpose_ros.compiled import data as compiled_data
from relpose_ros.compiled.data import BAD_WEIGHTS, NON_FINITE, WEIGHTS_OUT_OF_RANGE, ZERO_ROW
from relpose_ros.geometry.essential import essential

MIN_PAIRS = 8  # below this the 8-point baseline and the relaxation are underdetermined in general
WEIGHT_RANGE = (1e-100, 1e100)  # outside it, squares in norms and the noise floor under-/overflow
_F64 = np.dtype(np.float64)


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
    def num_effective(self) -> int:
        """Pairs with positive weight (zero-weight pairs carry no information)."""
        return int(np.count_nonzero(self.weights > 0))

    @cached_property
    def essential_data(self) -> np.ndarray:
        """C_E (9x9), built once per problem (O(N))."""
        return essential_data_matrix(self.f1, self.f2, self.weights)

    @classmethod
    def from_pass(cls, f1: np.ndarray, f2: np.ndarray, weights: np.ndarray, essential_data: np.ndarray,
                  num_effective: int, weight_unit: float) -> Problem:
        """A problem validated by a compiled pass that also computed its cached quantities."""
        p = cls(f1, f2, weights)
        p.__dict__.update(essential_data=essential_data, num_effective=num_effective, weight_unit=weight_unit)
        return p

    def subset(self, mask: np.ndarray, weights: np.ndarray | None = None) -> Problem:
        """The pairs selected by mask (with other weights if given); already validated."""
        w = self.weights[mask] if weights is None else np.asarray(weights, float)[mask]
        return Problem(self.f1[mask], self.f2[mask], w)


def essential_data_matrix(f1: np.ndarray, f2: np.ndarray, w: np.ndarray) -> np.ndarray:
    """C_E = sum_i w_i a_i a_i^T, a_i = f2_i (x) f1_i, so f1^T E f2 = a_i . vec(E) (compiled: one pass)."""
    return compiled_data.essential_data_matrix(np.ascontiguousarray(f1, dtype=float),
                                               np.ascontiguousarray(f2, dtype=float),
                                               np.ascontiguousarray(w, dtype=float))


def validate_bearings(f1, f2, weights=None) -> Problem:
    """Check shapes and values, normalize rows; raise ValueError with the reason (the rules:
    compiled.data.validated_pairs, shared with the fused fast solve)."""
    f1, f2, w = checked_arrays(f1, f2, weights)
    c = np.ascontiguousarray
    u1, u2, status, _, w_min, w_max = compiled_data.validated_pairs(c(f1), c(f2), c(w), *WEIGHT_RANGE)
    raise_if_invalid(status, w_min, w_max)
    return Problem(u1, u2, w)


def checked_arrays(f1, f2, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f1, f2, w) as float arrays with checked shapes (w all ones when None); values unchecked."""
    plain = type(f1) is np.ndarray and type(f2) is np.ndarray and f1.dtype is _F64 and f2.dtype is _F64
    if not plain:  # (a float64 dtype that is not the native singleton takes this path too)
        if any(np.iscomplexobj(a) for a in (f1, f2) if a is not None):
            raise ValueError("bearing vectors and weights must be real (got complex values)")
        f1 = np.asarray(f1, dtype=float)
        f2 = np.asarray(f2, dtype=float)
    if weights is not None and np.iscomplexobj(weights):
        raise ValueError("bearing vectors and weights must be real (got complex values)")
    if f1.ndim != 2 or f1.shape[1] != 3:
        raise ValueError(f"f1 must have shape (N, 3), got {f1.shape}")
    if f2.ndim != 2 or f2.shape[1] != 3:
        raise ValueError(f"f2 must have shape (N, 3), got {f2.shape}")
    if f1.shape[0] != f2.shape[0]:
        raise ValueError(f"f1 and f2 have different lengths ({f1.shape[0]} vs {f2.shape[0]})")
    n = f1.shape[0]
    if weights is None:
        return f1, f2, np.ones(n)
    w = np.asarray(weights, dtype=float).reshape(-1)
    if w.shape[0] != n:
        raise ValueError(f"weights has length {w.shape[0]}, expected {n}")
    return f1, f2, w


def raise_if_invalid(reason: int, w_min: float = 0.0, w_max: float = 0.0) -> None:
    """ValueError for a validation verdict (0: valid, nothing raised); bearings before weights."""
    if reason == NON_FINITE:
        raise ValueError("bearing vectors contain NaN or inf")
    if reason == ZERO_ROW:
        raise ValueError("bearing vectors contain zero vectors")
    if reason == BAD_WEIGHTS:
        raise ValueError("weights must be finite and non-negative")
    if reason == WEIGHTS_OUT_OF_RANGE:
        raise ValueError(f"positive weights must lie in [{WEIGHT_RANGE[0]:g}, {WEIGHT_RANGE[1]:g}] "
                         f"(got {w_min:.3g} .. {w_max:.3g}; rescale them)")


def epipolar_cost(problem: Problem, R: np.ndarray, t: np.ndarray) -> float:
    """sum_i w_i (t . (f1_i x R f2_i))^2 from the bearings (seed eq. 3): no cancellation, unlike a
    quadratic form in the data matrix (compiled: one pass)."""
    c = np.ascontiguousarray
    return compiled_data.epipolar_cost(c(problem.f1), c(problem.f2), c(problem.weights), c(R, dtype=float),
                                       c(t, dtype=float))


def essential_cost(CE: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    """e^T C_E e with e = vec([t]x R) (column-major): the same cost as a quadratic form in the data."""
    e = essential(R, t).reshape(-1, order="F")
    return float(e @ CE @ e)


def subsample_indices(n: int, max_pairs: int) -> np.ndarray | None:
    """Deterministic subsampling: max_pairs evenly spaced indices (first and last kept), None if n fits."""
    if max_pairs <= 0 or n <= max_pairs:
        return None
    return np.unique(np.round(np.linspace(0, n - 1, max_pairs)).astype(int))
