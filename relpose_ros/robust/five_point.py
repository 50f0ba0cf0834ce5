"""Minimal 5-point relative pose solvers for the RANSAC hypotheses of robust.py (ROS-free).

five_point_batch: many samples per call, on bearings directly (Stewenius, Engels, Nister 2006:
Groebner basis / action matrix), compiled. five_point: OpenCV's Nister solver on one sample, kept
as the reference the tests compare against.
"""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import five_point as compiled_five_point


def _to_front(f: np.ndarray) -> np.ndarray:
    """Rotation Q with (Q f_i)_z > 0 for a small sample (aligns the mean direction with +z)."""
    m = f.mean(axis=0)
    m /= max(np.linalg.norm(m), 1e-300)
    v = np.cross(m, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(v), m[2]
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    ang = np.arctan2(s, c)
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def five_point(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Up to 10 essential matrices (k, 3, 3) with f1^T E f2 = 0 from 5 pairs (OpenCV's Nister)."""
    import cv2

    if min(f1[:, 2].min(), f2[:, 2].min()) > 0.1:  # usual case: already in front of both cameras
        Q1 = Q2 = np.eye(3)
    else:
        Q1, Q2 = _to_front(f1), _to_front(f2)
    g1, g2 = f1 @ Q1.T, f2 @ Q2.T
    if min(g1[:, 2].min(), g2[:, 2].min()) < 1e-3:
        return np.zeros((0, 3, 3))
    p1, p2 = g1[:, :2] / g1[:, 2:], g2[:, :2] / g2[:, 2:]
    # cv2 convention: x2^T E x1 = 0 for (points1, points2); we pass (camera 2, camera 1).
    E, _ = cv2.findEssentialMat(p2, p1, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=1e9)
    if E is None:
        return np.zeros((0, 3, 3))
    E = E.reshape(-1, 3, 3)
    return np.einsum("ji,kjl,lm->kim", Q1, E, Q2)  # Q1^T E' Q2


def five_point_batch(f1: np.ndarray, f2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All real 5-point essential matrices for B samples at once: f1, f2 (B, 5, 3) bearings (any
    direction, no image-plane projection) -> (Es (B, 10, 3, 3) unit Frobenius norm, valid (B, 10))
    with f1^T E f2 = 0 on each sample; Es[b][valid[b]] are sample b's real roots.

    Stewenius, Engels, Nister 2006 (Groebner basis / action matrix): the null space of the 5x9
    epipolar system gives E = x X + y Y + z Z + W; det E = 0 and 2 E E^T E - tr(E E^T) E = 0 are
    10 cubics in (x, y, z) over 20 monomials; eliminating the 10 cubic monomials (10x10 solve)
    leaves the quotient basis b = (x^2, xy, xz, y^2, yz, z^2, x, y, z, 1) in which multiplication
    by x is a 10x10 matrix M with M b = x b: its real eigenvectors are the (up to 10) real
    solutions. A sample whose elimination is singular gets no roots. Compiled per sample
    (relpose_ros.compiled.five_point)."""
    return compiled_five_point.five_point_batch(np.ascontiguousarray(f1, dtype=float),
                                                np.ascontiguousarray(f2, dtype=float),
                                                *compiled_five_point.TABLES)
