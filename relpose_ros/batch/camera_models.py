"""COLMAP camera models (ids, parameter order) as the front-end's CameraModel, which undistorts.

Pixel coordinates follow COLMAP: the centre of the top-left pixel is (0.5, 0.5), and so are the
principal points of a COLMAP database; K^-1 maps them to normalized coordinates directly.
Distortion follows COLMAP's models (OPENCV = OpenCV's radial-tangential k1 k2 p1 p2; FULL_OPENCV
adds the rational k3..k6; OPENCV_FISHEYE = the equidistant model with k1..k4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros.frontend.camera import CameraModel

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

    def camera_model(self) -> CameraModel:
        """The same camera as the front-end's CameraModel (equidistant or radial-tangential)."""
        p = self.named_params()
        if self.model_name == "OPENCV_FISHEYE":
            D, model = [p[k] for k in ("k1", "k2", "k3", "k4")], "equidistant"
        else:
            D, model = radtan_coeffs(p), "rational_polynomial"
        return CameraModel(self.K, np.asarray(D), model, self.width, self.height)

    def bearings(self, pixels) -> np.ndarray:
        """(M, 2) COLMAP pixel coordinates -> (M, 3) unit bearings (NaN rows where undistortion fails)."""
        return self.camera_model().bearings(pixels)


def radtan_coeffs(p: dict) -> np.ndarray:
    """(k1, k2, p1, p2, k3, k4, k5, k6) of the rational radial-tangential model, zeros where absent."""
    k1 = p.get("k1", p.get("k", 0.0))
    return np.array([k1, p.get("k2", 0.0), p.get("p1", 0.0), p.get("p2", 0.0),
                     p.get("k3", 0.0), p.get("k4", 0.0), p.get("k5", 0.0), p.get("k6", 0.0)])
