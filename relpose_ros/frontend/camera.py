"""Camera models: distorted pixels -> unit bearings in the optical frame (z forward, x right, y down).

The one undistortion of the package (the front-end's CameraModel and the batch's COLMAP cameras):
plumb_bob and rational_polynomial are OpenCV's radial-tangential model (k1 k2 p1 p2 [k3 [k4 k5
k6]]), inverted by Newton iterations to convergence with a central-difference 2x2 Jacobian (as
COLMAP does); equidistant (k1..k4) by Newton on the angle. Points where the iteration does not
reproduce the distorted coordinates (outside the model's valid region, beyond 90 deg off-axis for
equidistant) get NaN bearings. project() is OpenCV's forward model (an independent check).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
RADTAN_COEFFS = 8  # k1 k2 p1 p2 k3 k4 k5 k6; shorter D are padded with zeros
_ITERATIONS = 100
_STEP_TOL = 1e-14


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
        if D.size > RADTAN_COEFFS:
            raise ValueError(f"{self.model} takes at most {RADTAN_COEFFS} coefficients (k1 k2 p1 p2 k3 k4 k5 k6), "
                             f"got {D.size}")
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
        """Distorted pixels (N, 2) -> undistorted normalized coordinates (N, 2) (x/z, y/z); NaN rows
        where the model cannot be inverted."""
        px = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        K = self.K
        xd = np.column_stack([(px[:, 0] - K[0, 2]) / K[0, 0], (px[:, 1] - K[1, 2]) / K[1, 1]])
        if self.model == "equidistant":
            return undistort_fisheye(xd, self.D)
        return undistort_radtan(xd, np.concatenate([self.D, np.zeros(RADTAN_COEFFS - self.D.size)]))

    def bearings(self, points_px) -> np.ndarray:
        """Distorted pixels (N, 2) -> unit bearings (N, 3) (NaN rows where undistortion fails)."""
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


def distort_radtan(xy: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Normalized undistorted (M, 2) -> distorted, OpenCV's rational radial-tangential model (c: 8 coefficients)."""
    k1, k2, p1, p2, k3, k4, k5, k6 = c
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    return np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])


def undistort_radtan(xd: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Newton iterations on distort(x) = xd with a central-difference 2x2 Jacobian (as COLMAP does)."""
    if not np.any(c):
        return xd
    x = xd.copy()
    h = 1e-7
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    for _ in range(_ITERATIONS):
        r = distort_radtan(x, c) - xd
        jx = (distort_radtan(x + ex, c) - distort_radtan(x - ex, c)) / (2 * h)
        jy = (distort_radtan(x + ey, c) - distort_radtan(x - ey, c)) / (2 * h)
        det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
        step = np.column_stack([jy[:, 1] * r[:, 0] - jy[:, 0] * r[:, 1],
                                -jx[:, 1] * r[:, 0] + jx[:, 0] * r[:, 1]]) / det[:, None]
        x = x - step
        if not np.nanmax(np.abs(step), initial=0.0) > _STEP_TOL:
            break
    bad = ~np.all(np.isfinite(x), axis=1) | (np.abs(distort_radtan(x, c) - xd).max(axis=1) > 1e-9)
    x[bad] = np.nan
    return x


def undistort_fisheye(xd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Equidistant model: theta_d = theta (1 + k1 th^2 + k2 th^4 + k3 th^6 + k4 th^8), Newton on theta."""
    rd = np.linalg.norm(xd, axis=1)
    th = rd.copy()
    for _ in range(_ITERATIONS):
        t2 = th * th
        g = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - rd
        dg = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
        step = g / dg
        th = th - step
        if not np.nanmax(np.abs(step), initial=0.0) > _STEP_TOL:
            break
    scale = np.where(rd > 1e-15, np.tan(th) / np.where(rd > 1e-15, rd, 1.0), 1.0)
    x = xd * scale[:, None]
    x[~((th >= 0) & (th < np.pi / 2))] = np.nan
    return x
