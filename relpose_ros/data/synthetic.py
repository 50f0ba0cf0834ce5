"""The seed's synthetic generator (§6.1), deterministic by seed.

Camera 1 sits at the origin with identity orientation. Points are drawn inside camera 1's field of
view at depths in [min_depth, max_depth] (>= 1 m); camera 2 gets a random position with |c| <= max_t
and an orientation looking at the point cloud (random roll and jitter), and only points inside both
fields of view are kept. Bearings get tangent-plane pixel noise for a focal length of 800 px
(as in Kneip and Lynen; focal_px changes it). Optional outliers replace a fraction of camera-2 bearings by random ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros.geometry.so3 import exp_so3

FOCAL_PX = 800.0


@dataclass(frozen=True)
class SyntheticInstance:
    f1: np.ndarray  # (N, 3) unit bearings in camera 1
    f2: np.ndarray  # (N, 3) unit bearings in camera 2
    R: np.ndarray  # ground truth: camera 2 in camera 1
    t: np.ndarray  # unit translation direction (zero vector if there is no translation)
    baseline: float  # |c| in metres
    points: np.ndarray  # (N, 3) points in camera 1
    outliers: np.ndarray  # (N,) bool, True where f2 was replaced


def _in_fov(p: np.ndarray, half_angle: float) -> np.ndarray:
    return (p[:, 2] > 0) & (np.arccos(np.clip(p[:, 2] / np.linalg.norm(p, axis=1), -1, 1)) < half_angle)


def random_cone(rng, n, half_angle):
    """Unit directions uniformly inside a cone of half-angle around +z."""
    cos_min = np.cos(half_angle)
    z = rng.uniform(cos_min, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z**2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def _look_at(target: np.ndarray, rng) -> np.ndarray:
    """Rotation (camera-to-world) whose z axis points at target, random roll."""
    z = target / np.linalg.norm(target)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    return R @ exp_so3(np.array([0, 0, rng.uniform(-np.pi, np.pi)]))


def add_pixel_noise(f: np.ndarray, sigma_px: float, rng, focal: float = FOCAL_PX) -> np.ndarray:
    """Perturb unit bearings in their tangent plane by sigma_px / focal, renormalize."""
    if sigma_px == 0:
        return f
    a = np.where(np.abs(f[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(f, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(f, e1)
    n = rng.normal(size=(f.shape[0], 2)) * (sigma_px / focal)
    g = f + n[:, :1] * e1 + n[:, 1:] * e2
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def random_unit(rng, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def make_instance(seed: int = 0, num_points: int = 10, sigma_px: float = 0.5, fov_deg: float = 100.0,
                  max_t: float = 2.0, min_depth: float = 1.0, max_depth: float = 8.0,
                  outlier_ratio: float = 0.0, translation: float | None = None,
                  planar: bool = False, focal_px: float = FOCAL_PX) -> SyntheticInstance:
    """One seeded instance of the seed's §6.1 experiment (defaults: the seed's reference setting).

    translation: fixes |c| (metres) instead of drawing it uniformly in [0, max_t].
    planar: put all points on one plane (a degenerate configuration for tests).
    focal_px: focal length that converts sigma_px to an angle (noise sigma_px / focal_px rad).
    """
    rng = np.random.default_rng(seed)
    half = np.radians(fov_deg) / 2.0
    for _ in range(1000):
        c = random_unit(rng, 1)[0] * (translation if translation is not None else rng.uniform(0, 1) * max_t)
        centre = np.array([0, 0, 0.5 * (min_depth + max_depth)])
        Rc = _look_at(centre - c + rng.normal(scale=0.3, size=3), rng)
        pts = []
        while sum(len(p) for p in pts) < num_points:
            d = random_cone(rng, 4 * num_points + 20, half)
            depth = rng.uniform(min_depth, max_depth, (d.shape[0], 1))
            p = d * depth
            if planar:
                p = p * (0.5 * (min_depth + max_depth) / p[:, 2:3])
            p2 = (p - c) @ Rc  # = Rc^T (p - c)
            pts.append(p[_in_fov(p2, half)])
            if len(pts) > 50:
                break
        P = np.concatenate(pts)[:num_points]
        if P.shape[0] == num_points:
            break
    else:  # pragma: no cover - only for absurd settings
        raise ValueError("could not place points in both fields of view")
    P2 = (P - c) @ Rc
    f1 = add_pixel_noise(P / np.linalg.norm(P, axis=1, keepdims=True), sigma_px, rng, focal_px)
    f2 = add_pixel_noise(P2 / np.linalg.norm(P2, axis=1, keepdims=True), sigma_px, rng, focal_px)
    out = np.zeros(num_points, dtype=bool)
    n_out = int(round(outlier_ratio * num_points))
    if n_out:
        idx = rng.choice(num_points, n_out, replace=False)
        f2[idx] = random_cone(rng, n_out, half)
        out[idx] = True
    nc = float(np.linalg.norm(c))
    t = c / nc if nc > 0 else np.zeros(3)
    return SyntheticInstance(f1, f2, Rc, t, nc, P, out)
