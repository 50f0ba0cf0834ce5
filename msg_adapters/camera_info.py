"""sensor_msgs/CameraInfo -> intrinsics, as pure functions of the message's fields.

Distortion models (the names of sensor_msgs/distortion_models.hpp): `plumb_bob` (k1 k2 p1 p2 k3),
`rational_polynomial` (k1 k2 p1 p2 k3 k4 k5 k6), `equidistant` (fisheye k1 k2 k3 k4). An empty
model or D with no coefficients means no distortion (pinhole). Works for rclpy and rosbags messages.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

DISTORTION_COEFFS = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,)}
PINHOLE = "plumb_bob"  # the model assumed for an empty distortion_model with empty D


class Intrinsics(NamedTuple):
    K: np.ndarray  # (3, 3) float64
    D: np.ndarray  # (n,) float64, n as DISTORTION_COEFFS[model]
    model: str
    width: int
    height: int


def intrinsics_from_parts(width, height, distortion_model: str, d, k) -> Intrinsics:
    """CameraInfo fields -> Intrinsics; ValueError with the reason.

    Rejected: zero image size, K not 9 finite numbers, K all zeros (an uncalibrated camera),
    fx, fy <= 0, K's last row not (0 0 1), unknown distortion model, wrong number of coefficients.
    """
    width, height = int(width), int(height)
    if width <= 0 or height <= 0:
        raise ValueError(f"camera_info image size {width}x{height} is empty")
    K = np.asarray(k, dtype=float).reshape(-1)
    if K.size != 9 or not np.all(np.isfinite(K)):
        raise ValueError("camera_info K must be 9 finite numbers")
    if not np.any(K):
        raise ValueError("camera_info K is all zeros (uncalibrated camera)")
    K = K.reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera_info K has non-positive focal length fx={K[0, 0]} fy={K[1, 1]}")
    if not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        raise ValueError(f"camera_info K is not an upper-triangular camera matrix: last row {K[2].tolist()}")
    D = np.asarray(d, dtype=float).reshape(-1)
    model = distortion_model or (PINHOLE if D.size == 0 else "")
    if model not in DISTORTION_COEFFS:
        raise ValueError(f"unknown distortion model {distortion_model!r}; expected one of "
                         f"{', '.join(DISTORTION_COEFFS)}")
    if not np.all(np.isfinite(D)):
        raise ValueError("camera_info D has non-finite coefficients")
    if D.size == 0:
        D = np.zeros(DISTORTION_COEFFS[model][-1])
    if D.size not in DISTORTION_COEFFS[model]:
        raise ValueError(f"{model} needs {' or '.join(map(str, DISTORTION_COEFFS[model]))} coefficients "
                         f"in D, got {D.size}")
    return Intrinsics(K, D, model, width, height)


def intrinsics_from_msg(msg) -> Intrinsics:
    """A sensor_msgs/CameraInfo (rclpy, rosbags; ROS 1's upper-case D, K too) -> Intrinsics, see
    intrinsics_from_parts."""
    d = msg.d if hasattr(msg, "d") else msg.D
    k = msg.k if hasattr(msg, "k") else msg.K
    return intrinsics_from_parts(msg.width, msg.height, msg.distortion_model, d, k)


def camera_info_parts(K, D, model: str, width: int, height: int) -> dict:
    """Intrinsics -> dict(width, height, distortion_model, d, k, r, p) for either message class.

    r = identity, p = [K | 0] (a monocular, unrectified camera).
    """
    K = np.asarray(K, dtype=float).reshape(3, 3)
    P = np.hstack([K, np.zeros((3, 1))])
    return {"width": int(width), "height": int(height), "distortion_model": model,
            "d": np.asarray(D, dtype=float).reshape(-1), "k": K.reshape(-1),
            "r": np.eye(3).reshape(-1), "p": P.reshape(-1)}
