"""The package's undistortion (relpose_ros/frontend/camera.py, Newton) against OpenCV's
cv2.undistortPoints / cv2.fisheye.undistortPoints iterated to convergence (what the front-end used
before), over every pixel of each camera: largest bearing-component difference, pixels only one of
them can undistort, how far each one's bearings re-project (cam.project) from their pixels, and
time per call.

    .venv/bin/python experiments/undistortion_vs_opencv.py
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from relpose_ros.data import render, tum
from relpose_ros.frontend.camera import CameraModel

_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def opencv_bearings(cam: CameraModel, px: np.ndarray) -> np.ndarray:
    p = px.reshape(-1, 1, 2)
    if cam.model == "equidistant":
        xy = cv2.fisheye.undistortPoints(p, cam.K, cam.D, criteria=_CRITERIA)
    else:
        xy = cv2.undistortPoints(p, cam.K, cam.D, criteria=_CRITERIA)
    f = np.hstack([xy.reshape(-1, 2), np.ones((len(px), 1))])
    return f / np.linalg.norm(f, axis=1, keepdims=True)


def cameras() -> dict:
    cams = {f"rendered {m}": render.default_camera(m) for m in ("plumb_bob", "rational_polynomial", "equidistant")}
    cams.update({f"TUM {k}": c.model() for k, c in tum.CAMERAS.items()})
    fr1 = tum.CAMERAS["freiburg1"]
    cams["freiburg1 without k3 (folds over)"] = CameraModel(fr1.K, np.array(fr1.dist[:4]), "plumb_bob")
    return cams


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def main() -> None:
    u, v = np.meshgrid(np.arange(640, dtype=float), np.arange(480, dtype=float))
    px = np.column_stack([u.ravel(), v.ravel()])
    print(f"{'camera':36s} {'max |diff|':>10s} {'NaN ours':>9s} {'reproj px ours':>14s} {'cv2':>9s} "
          f"{'ours ms':>8s} {'cv2 ms':>7s}")
    for name, cam in cameras().items():
        ours, t_ours = _timed(cam.bearings, px)
        ref, t_cv = _timed(opencv_bearings, cam, px)
        ok = np.isfinite(ours).all(axis=1)
        diff = np.abs(ours[ok] - ref[ok]).max()
        front = ref[:, 2] > 0
        e_ours = np.abs(cam.project(ours[ok]) - px[ok]).max()
        e_cv = np.abs(cam.project(ref[front]) - px[front]).max()
        print(f"{name:36s} {diff:10.2e} {int((~ok).sum()):9d} {e_ours:14.1e} {e_cv:9.1e} "
              f"{t_ours * 1e3:8.0f} {t_cv * 1e3:7.0f}")
    print("max |diff|: bearing components where ours is finite; reproj: over the pixels each one undistorts")


if __name__ == "__main__":
    main()
