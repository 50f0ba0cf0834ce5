"""COLMAP camera models (ids, parameter order) and pixels -> unit bearings by iterative undistortion.

Pixel coordinates follow COLMAP: the centre of the top-left pixel is (0.5, 0.5), and so are the
principal points of a COLMAP database; K^-1 maps them to normalized coordinates directly.
Distortion follows COLMAP's models (OPENCV = OpenCV's radial-tangential k1 k2 p1 p2; FULL_OPENCV
adds the rational k3..k6; OPENCV_FISHEYE = the equidistant model with k1..k4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# model id: (name, parameter names), as in COLMAP's camera_models.h
MODELS = {
    0: ("SIMPLE_PINHOLE", ("f", "cx", "cy")),
    1: ("PINHOLE", ("fx", "fy", "cx", "cy")),
    2: ("SIMPLE_RADIAL", ("f", "cx", "cy", "k")),
    3: ("RADIAL", ("f", "cx", "cy", "k1", "k2")),
    4: ("OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")),
    5: ("OPENCV_FISHEYE", ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")),
    6: ("FULL_OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")),
}
MODEL_IDS = {name: mid for mid, (name, _) in MODELS.items()}
_ITERATIONS = 100
_STEP_TOL = 1e-14


@dataclass(frozen=True)
class ColmapCamera:
    """One row of COLMAP's `cameras` table."""

    camera_id: int
    model: int
    width: int
    height: int
    params: tuple

    @property
    def model_name(self) -> str:
        return MODELS[self.model][0] if self.model in MODELS else f"model {self.model}"

    def named_params(self) -> dict:
        if self.model not in MODELS:
            raise ValueError(f"camera {self.camera_id}: unsupported COLMAP camera model id {self.model} "
                             f"(supported: {', '.join(n for n, _ in MODELS.values())})")
        names = MODELS[self.model][1]
        if len(self.params) != len(names):
            raise ValueError(f"camera {self.camera_id}: {self.model_name} needs {len(names)} params, "
                             f"got {len(self.params)}")
        p = dict(zip(names, map(float, self.params)))
        if "f" in p:
            p["fx"] = p["fy"] = p["f"]
        return p

    @property
    def K(self) -> np.ndarray:
        p = self.named_params()
        return np.array([[p["fx"], 0, p["cx"]], [0, p["fy"], p["cy"]], [0, 0, 1.0]])

    @property
    def focal_px(self) -> float:
        """Mean focal length in pixels (the unit of pixel-aware thresholds)."""
        p = self.named_params()
        return 0.5 * (p["fx"] + p["fy"])

    def bearings(self, pixels) -> np.ndarray:
        """(M, 2) COLMAP pixel coordinates -> (M, 3) unit bearings (NaN rows where undistortion fails)."""
        p = self.named_params()
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        xd = np.column_stack([(px[:, 0] - p["cx"]) / p["fx"], (px[:, 1] - p["cy"]) / p["fy"]])
        name = self.model_name
        if name == "OPENCV_FISHEYE":
            xy = _undistort_fisheye(xd, np.array([p[k] for k in ("k1", "k2", "k3", "k4")]))
        elif name in ("SIMPLE_PINHOLE", "PINHOLE"):
            xy = xd
        else:
            xy = _undistort_radtan(xd, radtan_coeffs(p))
        f = np.column_stack([xy, np.ones(len(xy))])
        return f / np.linalg.norm(f, axis=1, keepdims=True)


def radtan_coeffs(p: dict) -> np.ndarray:
    """(k1, k2, p1, p2, k3, k4, k5, k6) of the rational radial-tangential model, zeros where absent."""
    k1 = p.get("k1", p.get("k", 0.0))
    return np.array([k1, p.get("k2", 0.0), p.get("p1", 0.0), p.get("p2", 0.0),
                     p.get("k3", 0.0), p.get("k4", 0.0), p.get("k5", 0.0), p.get("k6", 0.0)])


def distort_radtan(xy: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Normalized undistorted (M, 2) -> distorted, OpenCV's rational radial-tangential model."""
    k1, k2, p1, p2, k3, k4, k5, k6 = c
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    return np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])


def _undistort_radtan(xd: np.ndarray, c: np.ndarray) -> np.ndarray:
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


def _undistort_fisheye(xd: np.ndarray, k: np.ndarray) -> np.ndarray:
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
