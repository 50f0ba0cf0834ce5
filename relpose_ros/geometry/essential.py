"""Essential matrices E = [t]x R and the symmetries of the epipolar objective (seed eq. 20-21)."""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.geometry.so3 import rotation_angle_deg, skew

W = np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]])  # rotation by 90 deg about e3 (H&Z §9.6.2)
W.setflags(write=False)


def essential(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """E = [t]x R, so f1^T E f2 = -t . (f1 x R f2)."""
    return skew(t) @ R


def project_essential(E: np.ndarray) -> np.ndarray:
    """Closest matrix with singular values (1, 1, 0) (up to scale) to E."""
    U, _, Vt = linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def decompose_essential(E: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 4 (R, t) with E ~ [t]x R, |t| = 1 (Hartley and Zisserman §9.6.2)."""
    U, _, Vt = linalg.svd(E)
    if linalg.det3(U) < 0:
        U = -U
    if linalg.det3(Vt) < 0:
        Vt = -Vt
    t = U[:, 2]
    return [(U @ W @ Vt, t), (U @ W @ Vt, -t), (U @ W.T @ Vt, t), (U @ W.T @ Vt, -t)]


def reflect_about(t: np.ndarray) -> np.ndarray:
    """P_t = 2 t t^T - I (seed eq. 20-21): the rotation symmetry of the objective."""
    return 2.0 * np.outer(t, t) - np.eye(3)


def symmetric_candidates(R: np.ndarray, t: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 4 equal-cost solutions (R, t), (R, -t), (P_t R, t), (P_t R, -t) (seed eq. 21)."""
    PR = reflect_about(t) @ R
    return [(R, t), (R, -t), (PR, t), (PR, -t)]


def separation_deg(R: np.ndarray, t: np.ndarray, R2: np.ndarray) -> float:
    """Rotation angle from R2 to the nearest rotation of the symmetric solutions of (R, t)."""
    return min(rotation_angle_deg(Rk, R2) for Rk, _ in symmetric_candidates(R, t)[::2])
