"""Triangulated depths and the cheirality count (points in front of both cameras, Alg. 1 step 11)."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled import geometry as compiled_geometry


def triangulation_depths(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Depths (d1, d2) with d1 f1 ~= R (d2 f2) + t, per pair (midpoint least squares)."""
    g = f2 @ R.T  # R f2 in camera-1 frame
    # [f1, -g] [d1, d2]^T = t in least squares, per pair (2x2 normal equations)
    a = np.einsum("ij,ij->i", f1, f1)
    b = -np.einsum("ij,ij->i", f1, g)
    c = np.einsum("ij,ij->i", g, g)
    p = f1 @ t
    q = -(g @ t)
    det = a * c - b * b
    safe = np.where(np.abs(det) < 1e-15, np.nan, det)
    return (c * p - b * q) / safe, (a * q - b * p) / safe


def cheirality_counts(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[int, int]:
    """Pairs in front of both cameras for (R, t) and for (R, -t), from one triangulation (depths
    flip sign with t; compiled.geometry.cheirality_counts, the loop of triangulation_depths)."""
    return compiled_geometry.cheirality_counts(np.ascontiguousarray(f1, dtype=float),
                                               np.ascontiguousarray(f2, dtype=float),
                                               np.ascontiguousarray(R, dtype=float),
                                               np.ascontiguousarray(t, dtype=float))


def cheirality_count(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> int:
    """Number of pairs whose triangulated point is in front of both cameras."""
    return cheirality_counts(f1, f2, R, t)[0]


def determined_behind(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray, min_parallax: float) -> int:
    """Pairs whose triangulated point is behind a camera although their parallax |f1 x R f2| (sine of
    the ray angle) exceeds min_parallax: below it, bearing noise can flip the depth signs, so such a
    pair says nothing about which pose is physically possible. Parallel rays (no depths) are never
    counted."""
    d1, d2 = triangulation_depths(f1, f2, R, t)
    parallax = np.linalg.norm(np.cross(f1, f2 @ R.T), axis=1)
    behind = np.isfinite(d1) & np.isfinite(d2) & ~((d1 > 0) & (d2 > 0))
    return int(np.count_nonzero(behind & (parallax > min_parallax)))
