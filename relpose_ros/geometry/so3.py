"""Small geometry helpers on SO(3) x S^2 (no ROS, numpy only).

Convention (GUIDE §1): (R, t) is camera 2 in camera 1, X1 = R @ X2 + s * t, s > 0, |t| = 1.
"""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg as small_linalg


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x such that skew(v) @ w == cross(v, w)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def tangent_basis(t: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis [b1, t x b1] of the plane orthogonal to the unit vector t
    (b1 = t x e1, or t x e2 when t is near e1)."""
    x, y, z = t
    b1 = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])
    b1 /= np.sqrt(b1 @ b1)
    b2 = np.array([y * b1[2] - z * b1[1], z * b1[0] - x * b1[2], x * b1[1] - y * b1[0]])
    return np.stack([b1, b2], axis=1)


def project_so3(M: np.ndarray) -> np.ndarray:
    """Closest rotation to M in Frobenius norm (SVD with det fix)."""
    U, _, Vt = small_linalg.svd(M)
    if small_linalg.det3(U @ Vt) < 0:
        U = U * np.array([1.0, 1.0, -1.0])
    return U @ Vt


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula."""
    th = float(np.linalg.norm(w))
    K = skew(w)
    if th < 1e-12:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1.0 - np.cos(th)) / th**2 * K @ K


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (inverse of exp_so3), robust near 0 and pi."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * w
    if np.pi - th < 1e-4:
        B = 0.5 * (R + np.eye(3))
        axis = B[:, int(np.argmax(np.diag(B)))]
        axis = axis / np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * np.sin(th)) * w


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotations, degrees."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def direction_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two (nonzero) direction vectors, degrees (sign matters)."""
    c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def reflect_about(t: np.ndarray) -> np.ndarray:
    """P_t = 2 t t^T - I (seed eq. 20-21): the rotation symmetry of the objective."""
    return 2.0 * np.outer(t, t) - np.eye(3)


def symmetric_candidates(R: np.ndarray, t: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 4 equal-cost solutions (R, t), (R, -t), (P_t R, t), (P_t R, -t) (seed eq. 21)."""
    PR = reflect_about(t) @ R
    return [(R, t), (R, -t), (PR, t), (PR, -t)]


def triangulation_depths(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Depths (d1, d2) with d1 f1 ~= R (d2 f2) + t, per pair (midpoint least squares)."""
    g = f2 @ R.T  # R f2 in camera-1 frame
    # Solve [f1, -g] [d1, d2]^T = t in least squares, per pair (2x2 normal equations).
    a = np.einsum("ij,ij->i", f1, f1)
    b = -np.einsum("ij,ij->i", f1, g)
    c = np.einsum("ij,ij->i", g, g)
    p = f1 @ t
    q = -(g @ t)
    det = a * c - b * b
    safe = np.where(np.abs(det) < 1e-15, np.nan, det)
    d1 = (c * p - b * q) / safe
    d2 = (a * q - b * p) / safe
    return d1, d2


def cheirality_counts(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[int, int]:
    """cheirality_count for (R, t) and for (R, -t) from one triangulation (depths flip sign with t)."""
    d1, d2 = triangulation_depths(f1, f2, R, t)
    return int(np.count_nonzero((d1 > 0) & (d2 > 0))), int(np.count_nonzero((d1 < 0) & (d2 < 0)))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays (np.cross without its axis bookkeeping, ~5x faster at N = 100)."""
    return a[:, _P1] * b[:, _P2] - a[:, _P2] * b[:, _P1]


_P1, _P2 = [1, 2, 0], [2, 0, 1]


def cheirality_count(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> int:
    """Number of pairs whose triangulated point is in front of both cameras (Alg. 1 step 11)."""
    d1, d2 = triangulation_depths(f1, f2, R, t)
    return int(np.sum((d1 > 0) & (d2 > 0)))
