"""Image loading and ground-truth checks for real image pairs (OpenCV, no ROS).

load_gray() reads an image file; bearings() -> unit vectors from distorted pixels (plumb_bob);
epipolar_error_deg() -> the angular epipolar error w.r.t. a known relative pose, gt_filtered() the
matches within a bound of it (the recorders' --gt-filter).
Detection and matching live in relpose_ros.frontend.matching (re-exported here).
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from relpose_ros.frontend.camera import CameraModel
from relpose_ros.frontend.matching import (DETECTORS, WEIGHTINGS, FeatureError, Features,  # noqa: F401
                                           detect, make_detector, match, scale_weights,
                                           unique_locations)


def load_gray(path) -> np.ndarray:
    """Grayscale image or FeatureError (cv2.imread returns None on unreadable files)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
    if img is None:
        raise FeatureError(f"unreadable image {path}")
    return img


def bearings(points: np.ndarray, K: np.ndarray, dist) -> np.ndarray:
    """Pixels (K, 2) -> unit bearings (K, 3), undistorted with the plumb_bob model (k1 k2 p1 p2 [k3])."""
    return CameraModel(K, dist, "plumb_bob").bearings(points)


def epipolar_error_deg(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per pair: the larger of the angles (deg) of f1 to its epipolar plane in camera 1 and of f2
    to its epipolar plane in camera 2, for camera 2 in camera 1 = (R, t) (X1 = R X2 + s t).

    Without translation (|t| ~ 0) the angle between f1 and R f2 is used instead.
    At focal length f px, 1 px is about degrees(1 / f): 0.11 deg for the freiburg cameras.
    """
    nt = np.linalg.norm(t)
    g = f2 @ R.T  # R f2
    if nt < 1e-12:
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", f1, g), -1, 1)))
    u = t / nt
    n1 = np.cross(u, g)  # normal of the epipolar plane in camera 1
    n2 = np.cross(u, f1) @ R  # R^T (u x f1): the same plane seen from camera 2
    a1 = _plane_angle(f1, n1)
    a2 = _plane_angle(f2, n2)
    return np.degrees(np.maximum(a1, a2))


def gt_filtered(matches, T: np.ndarray, max_deg: float):
    """frontend CameraMatches whose epipolar_error_deg w.r.t. T (4x4, camera 2 in camera 1) <= max_deg."""
    if len(matches) == 0:
        return matches
    return matches.select(epipolar_error_deg(matches.f1, matches.f2, T[:3, :3], T[:3, 3]) <= max_deg)


def _plane_angle(f, n):
    nn = np.linalg.norm(n, axis=1)
    s = np.abs(np.einsum("ij,ij->i", f, n)) / np.where(nn < 1e-15, 1.0, nn)
    return np.where(nn < 1e-15, 0.0, np.arcsin(np.clip(s, 0, 1)))
