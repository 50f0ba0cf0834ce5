"""Synthetic matches along a smooth handheld-like trajectory (no ROS, no images).

The camera walks forward with sinusoidal sway, bob and small head rotations. For each pair (i, i+k)
points follow the synthetic generator's model (relpose_ros.data.synthetic): directions inside camera 1's
field of view at depths [min_depth, max_depth], kept when inside camera 2's field of view, bearings
with tangent-plane pixel noise sigma_px at the generator's focal length (800 px).
"""
from __future__ import annotations

import numpy as np

from relpose_ros.data.frames import MatchFrame
from relpose_ros.geometry.so3 import exp_so3
from relpose_ros.data.synthetic import FOCAL_PX, add_pixel_noise, random_cone


def trajectory(num_frames: int, rate_hz: float = 5.0, speed: float = 1.0):
    """Camera-to-world (R_wc (M,3,3), c_w (M,3)) of a smooth handheld walk along +z (optical axis)."""
    s = np.arange(num_frames) / rate_hz
    c = np.stack([0.25 * np.sin(0.9 * s), 0.05 * np.sin(3.1 * s + 0.3), speed * s], axis=1)
    ang = np.stack([0.06 * np.sin(1.3 * s + 1.0), 0.10 * np.sin(0.7 * s), 0.04 * np.sin(2.1 * s)], axis=1)
    return np.stack([exp_so3(a) for a in ang]), c


def pair_points(rng, R, t, n, fov_deg=100.0, min_depth=1.0, max_depth=8.0):
    """n points in camera 1 visible from camera 2 at X1 = R X2 + t; returns (P1, P2)."""
    half = np.radians(fov_deg) / 2
    got1, got2 = [], []
    while sum(len(p) for p in got1) < n:
        P1 = random_cone(rng, 4 * n, half) * rng.uniform(min_depth, max_depth, (4 * n, 1))
        P2 = (P1 - t) @ R  # R^T (P1 - t)
        ok = (P2[:, 2] > 0) & (P2[:, 2] / np.linalg.norm(P2, axis=1) > np.cos(half))
        got1.append(P1[ok])
        got2.append(P2[ok])
    return np.concatenate(got1)[:n], np.concatenate(got2)[:n]


def synth_frames(num_pairs: int = 20, num_points: int = 100, sigma_px: float = 0.5, step: int = 1,
                 rate_hz: float = 5.0, seed: int = 0, start_ns: int = 1_700_000_000 * 10**9,
                 frame_id: str = "camera_optical") -> list[MatchFrame]:
    """MatchFrames of pairs (i, i+step), stamped at frame i+step; ground truth metric T_12."""
    if num_pairs < 1 or num_points < 0 or sigma_px < 0 or step < 1 or rate_hz <= 0:
        raise ValueError("need num_pairs >= 1, num_points >= 0, sigma_px >= 0, step >= 1, rate > 0")
    rng = np.random.default_rng(seed)
    Rw, cw = trajectory(num_pairs + step, rate_hz)
    frames = []
    for i in range(num_pairs):
        j = i + step
        R = Rw[i].T @ Rw[j]
        t = Rw[i].T @ (cw[j] - cw[i])
        P1, P2 = pair_points(rng, R, t, num_points)
        f1 = add_pixel_noise(_unit(P1), sigma_px, rng, FOCAL_PX)
        f2 = add_pixel_noise(_unit(P2), sigma_px, rng, FOCAL_PX)
        stamp = start_ns + int(round(j * 1e9 / rate_hz))
        frames.append(MatchFrame(stamp, frame_id, f1, f2, None, R, t, FOCAL_PX))
    return frames


def _unit(P):
    return P / np.linalg.norm(P, axis=1, keepdims=True)
