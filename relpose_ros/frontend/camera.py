"""Camera models: distorted pixels -> unit bearings in the optical frame (z forward, x right, y down).

plumb_bob and rational_polynomial use cv2.undistortPoints iterated to convergence (its default of 5
fixed iterations leaves ~0.1 px at the corners of a freiburg1 image); equidistant uses
cv2.fisheye.undistortPoints. Bearings of points beyond 90 deg off-axis are not representable.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics of one camera: K (3x3), D (distortion coefficients of `model`), image size."""

    K: np.ndarray
    D: np.ndarray
    model: str = "plumb_bob"
    width: int = 0
    height: int = 0
    _key: tuple = field(init=False, repr=False)

    def __post_init__(self):
        K = np.asarray(self.K, dtype=float).reshape(3, 3)
        D = np.asarray(self.D, dtype=float).reshape(-1)
        if self.model not in MODELS:
            raise ValueError(f"unknown distortion model {self.model!r}; expected one of {', '.join(MODELS)}")
        if self.model == "equidistant" and D.size != 4:
            raise ValueError(f"equidistant needs 4 coefficients, got {D.size}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError("focal lengths must be positive")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "_key", (self.model, int(self.width), int(self.height),
                                          K.tobytes(), D.tobytes()))

    def __eq__(self, other):
        return isinstance(other, CameraModel) and self._key == other._key

    def __hash__(self):
        return hash(self._key)

    @property
    def focal_px(self) -> float:
        """Pixels per unit normalized coordinate: the geometric mean of fx and fy."""
        return float(np.sqrt(self.K[0, 0] * self.K[1, 1]))

    def normalized(self, points_px) -> np.ndarray:
        """Distorted pixels (N, 2) -> undistorted normalized coordinates (N, 2) (x/z, y/z)."""
        p = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
        if len(p) == 0:
            return np.zeros((0, 2))
        if self.model == "equidistant":
            xy = cv2.fisheye.undistortPoints(p, self.K, self.D, criteria=_CRITERIA)
        else:
            xy = cv2.undistortPoints(p, self.K, self.D, criteria=_CRITERIA)
        return xy.reshape(-1, 2)

    def bearings(self, points_px) -> np.ndarray:
        """Distorted pixels (N, 2) -> unit bearings (N, 3)."""
        xy = self.normalized(points_px)
        f = np.hstack([xy, np.ones((len(xy), 1))])
        return f / np.linalg.norm(f, axis=1, keepdims=True)

    def project(self, points_cam) -> np.ndarray:
        """3D points (N, 3) in the optical frame (z > 0) -> distorted pixels (N, 2): the forward model."""
        P = np.asarray(points_cam, dtype=np.float64).reshape(-1, 1, 3)
        if len(P) == 0:
            return np.zeros((0, 2))
        z = np.zeros(3)
        if self.model == "equidistant":
            uv, _ = cv2.fisheye.projectPoints(P, z, z, self.K, self.D)
        else:
            uv, _ = cv2.projectPoints(P, z, z, self.K, self.D)
        return uv.reshape(-1, 2)
