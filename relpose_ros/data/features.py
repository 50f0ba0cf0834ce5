"""Feature matching and bearing vectors for real image pairs (OpenCV, no ROS).

detect() -> Features; match() -> index pairs (ratio test in both directions + mutual check), unique_locations() drops
repeated keypoint locations; scale_weights() -> per-match inverse-variance weights from the keypoint sizes;
bearings() -> unit vectors in the optical frame (z forward) from undistorted keypoints;
epipolar_error_deg() -> the angular epipolar error w.r.t. a known relative pose, used by --gt-filter.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

DETECTORS = ("sift", "orb")
WEIGHTINGS = ("none", "scale")  # relpose_record_tum --weights


class FeatureError(ValueError):
    """Unreadable image or bad option; the message is one line meant for the user."""


@dataclass(frozen=True)
class Features:
    points: np.ndarray  # (K, 2) pixel coordinates (distorted, as detected)
    descriptors: np.ndarray | None  # (K, D) or None when nothing was detected
    sizes: np.ndarray | None = None  # (K,) keypoint diameters in px (cv2.KeyPoint.size)


def load_gray(path) -> np.ndarray:
    """Grayscale image or FeatureError (cv2.imread returns None on unreadable files)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
    if img is None:
        raise FeatureError(f"unreadable image {path}")
    return img


def make_detector(kind: str = "sift", max_features: int = 2000):
    if kind == "sift":
        return cv2.SIFT_create(nfeatures=max_features)
    if kind == "orb":
        return cv2.ORB_create(nfeatures=max_features)
    raise FeatureError(f"unknown detector {kind!r}; expected one of {', '.join(DETECTORS)}")


def detect(img: np.ndarray, detector) -> Features:
    kps, desc = detector.detectAndCompute(img, None)
    pts = np.array([k.pt for k in kps], dtype=float).reshape(-1, 2)
    return Features(pts, desc, np.array([k.size for k in kps], dtype=float))


def scale_weights(size1: np.ndarray, size2: np.ndarray) -> np.ndarray:
    """Inverse-variance weights w_i proportional to 1 / (s1_i^2 + s2_i^2) for matched keypoints of
    sizes s1, s2 (px), normalized to median 1.

    A scale-space keypoint is localized to a fraction of its scale, so its position noise has a
    standard deviation proportional to its size; the epipolar residual of a match sums the noise of
    both keypoints, hence variance ~ s1^2 + s2^2. Only the ratios matter to the solver (its cost is
    sum w_i r_i^2); the median normalization keeps the weights near 1.
    """
    v = np.asarray(size1, float) ** 2 + np.asarray(size2, float) ** 2
    if v.size == 0:
        return v
    if not np.all(np.isfinite(v)) or v.min() <= 0:
        raise FeatureError("keypoint sizes must be positive and finite")
    return np.median(v) / v


def match(a: Features, b: Features, ratio: float = 0.8) -> np.ndarray:
    """(M, 2) indices (into a, into b) passing Lowe's ratio test both ways and the mutual check."""
    if a.descriptors is None or b.descriptors is None or len(a.points) < 2 or len(b.points) < 2:
        return np.zeros((0, 2), dtype=int)
    norm = cv2.NORM_HAMMING if a.descriptors.dtype == np.uint8 else cv2.NORM_L2
    matcher = cv2.BFMatcher(norm)
    fwd = _ratio_best(matcher.knnMatch(a.descriptors, b.descriptors, k=2), ratio)
    bwd = _ratio_best(matcher.knnMatch(b.descriptors, a.descriptors, k=2), ratio)
    pairs = [(q, t) for q, t in fwd.items() if bwd.get(t) == q]
    return np.array(sorted(pairs), dtype=int).reshape(-1, 2)


def unique_locations(a: Features, b: Features, idx: np.ndarray, tol_px: float = 0.01) -> np.ndarray:
    """Drop matches that repeat a keypoint location in either image (SIFT emits one keypoint per
    dominant orientation at the same place); the first match of a location is kept."""
    if len(idx) == 0:
        return idx
    keep = np.ones(len(idx), bool)
    for pts in (a.points[idx[:, 0]], b.points[idx[:, 1]]):
        _, first = np.unique(np.round(pts / tol_px).astype(np.int64), axis=0, return_index=True)
        mask = np.zeros(len(idx), bool)
        mask[first] = True
        keep &= mask
    return idx[keep]


def _ratio_best(knn, ratio: float) -> dict:
    out = {}
    for m in knn:
        if len(m) == 2 and m[0].distance < ratio * m[1].distance:
            out[m[0].queryIdx] = m[0].trainIdx
    return out


def bearings(points: np.ndarray, K: np.ndarray, dist) -> np.ndarray:
    """Pixels (K, 2) -> unit bearings (K, 3), undistorted with cv2.undistortPoints."""
    if len(points) == 0:
        return np.zeros((0, 3))
    xy = cv2.undistortPoints(points.reshape(-1, 1, 2).astype(np.float64), K,
                             np.asarray(dist, dtype=np.float64)).reshape(-1, 2)
    f = np.hstack([xy, np.ones((len(xy), 1))])
    return f / np.linalg.norm(f, axis=1, keepdims=True)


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


def _plane_angle(f, n):
    nn = np.linalg.norm(n, axis=1)
    s = np.abs(np.einsum("ij,ij->i", f, n)) / np.where(nn < 1e-15, 1.0, nn)
    return np.where(nn < 1e-15, 0.0, np.arcsin(np.clip(s, 0, 1)))
