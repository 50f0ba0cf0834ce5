"""Per-pair residuals of the epipolar, rotation-only and homography models (numpy, no ROS)."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import scoring as compiled_scoring

_P1, _P2 = [1, 2, 0], [2, 0, 1]


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays (np.cross without its axis bookkeeping)."""
    return a[:, _P1] * b[:, _P2] - a[:, _P2] * b[:, _P1]


def algebraic(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """r_i = t . (f1_i x R f2_i), the seed's residual (eq. 3; the cost is sum w_i r_i^2)."""
    return cross_rows(f1, f2 @ R.T) @ t


def sampson_angular(f1: np.ndarray, f2: np.ndarray, E: np.ndarray) -> np.ndarray:
    """First-order angular error (rad) of f1^T E f2 = 0 over both bearings' tangent planes.

    e_i = |r_i| / sqrt(|P1 E f2|^2 + |P2 E^T f1|^2), r_i = f1^T E f2, P = I - f f^T. With
    tangent-plane noise sigma per axis on each bearing, e_i ~ N(0, sigma^2) to first order.
    Compiled (relpose_ros.compiled.scoring.sampson_angular).
    """
    c = np.ascontiguousarray
    return compiled_scoring.sampson_angular(c(f1, dtype=float), c(f2, dtype=float), c(E, dtype=float))


def rotation_sq(f1: np.ndarray, f2: np.ndarray, R: np.ndarray) -> np.ndarray:
    """|f1_i - R f2_i|^2, the rotation-only model's residuals."""
    d = f1 - f2 @ R.T
    return np.einsum("ij,ij->i", d, d)


def homography_sq(f1: np.ndarray, f2: np.ndarray, H: np.ndarray) -> np.ndarray:
    """|f1_i - normalize(H f2_i)|^2 with the sign of H f2_i aligned to f1_i."""
    g = f2 @ H.T
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    g *= np.sign(np.einsum("ij,ij->i", g, f1))[:, None]
    return rotation_sq(f1, g, np.eye(3))
