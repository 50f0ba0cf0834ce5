"""Rotations: hat map, exponential and logarithm, projection onto SO(3), angles (numpy only).

Convention: (R, t) is camera 2 in camera 1, X1 = R @ X2 + s * t, s > 0, |t| = 1.
"""
from __future__ import annotations


import numpy as np

from relpose_ros import linalg
from relpose_ros.compiled import dense

GENERATORS = np.stack([np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
                       np.array([[0.0, 0, 1], [0, 0, 0], [-1, 0, 0]]),
                       np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 0]])])  # [e_k]x, the so(3) basis
GENERATORS.setflags(write=False)


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x such that skew(v) @ w == cross(v, w)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(w: np.ndarray) -> np.ndarray:
    """exp([w]x) by Rodrigues' formula (the compiled kernel of compiled/dense.py)."""
    w0, w1, w2 = np.asarray(w, float).tolist()
    return dense.exp_so3(w0, w1, w2)


def exp_so3_batch(w: np.ndarray) -> np.ndarray:
    """exp([w_k]x) for rows w_k of a (K, 3) array, (K, 3, 3) (same formula as exp_so3)."""
    th2 = np.einsum("ki,ki->k", w, w)
    small = th2 < 1e-24
    th2s = np.where(small, 1.0, th2)
    th = np.sqrt(th2s)
    a = np.where(small, 1.0, np.sin(th) / th)
    b = np.where(small, 0.5, (1.0 - np.cos(th)) / th2s)
    W = (w @ GENERATORS.reshape(3, 9)).reshape(-1, 3, 3)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (inverse of exp_so3), robust near 0 and pi (the compiled kernel of
    compiled/dense.py)."""
    return dense.log_so3(np.ascontiguousarray(R, dtype=float))


def project_so3(M: np.ndarray) -> np.ndarray:
    """Closest rotation to M in Frobenius norm (SVD with det fix)."""
    U, _, Vt = linalg.svd(M)
    if linalg.det3(U @ Vt) < 0:
        U = U * np.array([1.0, 1.0, -1.0])
    return U @ Vt


def project_so3_batch(M: np.ndarray) -> np.ndarray:
    """project_so3 for a (K, 3, 3) stack."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U * np.stack([np.ones_like(d), np.ones_like(d), np.where(d == 0, 1.0, d)], axis=-1)[:, None, :]
    return U @ Vt


def tangent_basis(t: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis [b1, t x b1] of the plane orthogonal to the unit vector t
    (b1 = t x e1, or t x e2 when t is near e1)."""
    x, y, z = t
    b1 = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])
    b1 /= np.sqrt(b1 @ b1)
    b2 = np.array([y * b1[2] - z * b1[1], z * b1[0] - x * b1[2], x * b1[1] - y * b1[0]])
    return np.stack([b1, b2], axis=1)


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotations, degrees."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def direction_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two (nonzero) direction vectors, degrees (sign matters)."""
    c = a @ b / (linalg.norm(a) * linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def kabsch(f1: np.ndarray, f2: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Global minimizer of sum w |f1 - R f2|^2 over SO(3) (orthogonal Procrustes, closed form)."""
    return project_so3((f1 * w[:, None]).T @ f2)
