"""Feature detection and matching (OpenCV SIFT / ORB), no ROS.

make_detector() + detect() -> Features; match() -> index pairs passing Lowe's ratio test (both ways
and the mutual check, or forward only); unique_locations() drops repeated keypoint locations;
bucket() keeps the best matches per grid cell for coverage; scale_weights() -> per-match
inverse-variance weights from the keypoint sizes.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

DETECTORS = ("sift", "orb")
WEIGHTINGS = ("none", "scale")


class FeatureError(ValueError):
    """Unreadable image or bad option; the message is one line meant for the user."""


@dataclass(frozen=True)
class Features:
    points: np.ndarray  # (K, 2) pixel coordinates (distorted, as detected)
    descriptors: np.ndarray | None  # (K, D) or None when nothing was detected
    sizes: np.ndarray | None = None  # (K,) keypoint diameters in px (cv2.KeyPoint.size)


def make_detector(kind: str = "sift", max_features: int = 2000):
    if kind == "sift":
        return cv2.SIFT_create(nfeatures=max_features)
    if kind == "orb":
        return cv2.ORB_create(nfeatures=max_features)
    raise FeatureError(f"unknown detector {kind!r}; expected one of {', '.join(DETECTORS)}")


def detect(img: np.ndarray, detector) -> Features:
    """Keypoints and descriptors of an 8-bit single-channel image."""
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


def match(a: Features, b: Features, ratio: float = 0.8, mutual: bool = True) -> np.ndarray:
    """(M, 2) indices (into a, into b), sorted, passing the ratio test a -> b (and, with mutual,
    b -> a with each side the other's best match)."""
    return match_scored(a, b, ratio, mutual)[0]


def match_scored(a: Features, b: Features, ratio: float = 0.8, mutual: bool = True):
    """match() plus each match's distance ratio best / second best (a -> b; lower is better)."""
    if a.descriptors is None or b.descriptors is None or len(a.points) < 2 or len(b.points) < 2:
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    norm = cv2.NORM_HAMMING if a.descriptors.dtype == np.uint8 else cv2.NORM_L2
    matcher = cv2.BFMatcher(norm)
    fwd = _ratio_best(matcher.knnMatch(a.descriptors, b.descriptors, k=2), ratio)
    if mutual:
        bwd = _ratio_best(matcher.knnMatch(b.descriptors, a.descriptors, k=2), ratio)
        fwd = {q: v for q, v in fwd.items() if v[0] in bwd and bwd[v[0]][0] == q}
    pairs = sorted((q, t, s) for q, (t, s) in fwd.items())
    idx = np.array([(q, t) for q, t, _ in pairs], dtype=int).reshape(-1, 2)
    return idx, np.array([s for *_, s in pairs], dtype=float)


def _ratio_best(knn, ratio: float) -> dict:
    """{query index: (train index, best / second-best distance)} for matches passing the ratio test."""
    out = {}
    for m in knn:
        if len(m) == 2 and m[0].distance < ratio * m[1].distance:
            out[m[0].queryIdx] = (m[0].trainIdx, m[0].distance / max(m[1].distance, 1e-300))
    return out


def unique_locations(a: Features, b: Features, idx: np.ndarray, tol_px: float = 0.01) -> np.ndarray:
    """Drop matches that repeat a keypoint location in either image (SIFT emits one keypoint per
    dominant orientation at the same place); the first match of a location is kept."""
    return idx[unique_mask(a, b, idx, tol_px)]


def unique_mask(a: Features, b: Features, idx: np.ndarray, tol_px: float = 0.01) -> np.ndarray:
    """Boolean mask of the matches unique_locations keeps."""
    keep = np.ones(len(idx), bool)
    if len(idx) == 0:
        return keep
    for pts in (a.points[idx[:, 0]], b.points[idx[:, 1]]):
        _, first = np.unique(np.round(pts / tol_px).astype(np.int64), axis=0, return_index=True)
        mask = np.zeros(len(idx), bool)
        mask[first] = True
        keep &= mask
    return keep


def bucket(points: np.ndarray, score: np.ndarray, width: int, height: int, cols: int, rows: int,
           per_cell: int) -> np.ndarray:
    """Mask keeping at most per_cell matches (lowest score first) in each cell of a cols x rows grid
    over a width x height image; the matches' order is unchanged."""
    points = np.asarray(points, float).reshape(-1, 2)
    if per_cell <= 0 or len(points) == 0:
        return np.ones(len(points), bool)
    if cols < 1 or rows < 1 or width <= 0 or height <= 0:
        raise FeatureError("bucketing needs cols, rows >= 1 and a known image size")
    cx = np.clip((points[:, 0] * cols / width).astype(int), 0, cols - 1)
    cy = np.clip((points[:, 1] * rows / height).astype(int), 0, rows - 1)
    cell = cy * cols + cx
    order = np.lexsort((np.arange(len(points)), np.asarray(score, float), cell))  # by cell, then score
    sorted_cell = cell[order]
    start = np.searchsorted(sorted_cell, sorted_cell, side="left")
    rank = np.arange(len(order)) - start
    keep = np.zeros(len(points), bool)
    keep[order[rank < per_cell]] = True
    return keep
