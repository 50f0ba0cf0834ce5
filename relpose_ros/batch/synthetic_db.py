"""Synthetic inputs for batch runs: COLMAP databases and pair tasks from relpose_ros.data.synthetic.

Instance k becomes images 2k+1 (camera 1) and 2k+2 (camera 2) with their own camera, keypoints
= the bearings projected (and distorted) by that camera in COLMAP pixel coordinates, and one
`matches` row per point. The ground truth of pair k is instance k's (R, t).
"""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from relpose_ros.batch.camera_models import MODEL_IDS, ColmapCamera, radtan_coeffs
from relpose_ros.frontend.camera import distort_radtan
from relpose_ros.batch.colmap_db import create_tables, write_camera, write_image, write_keypoints, write_matches
from relpose_ros.batch.tasks import PairTask
from relpose_ros.data.synthetic import FOCAL_PX, make_instance

WIDTH, HEIGHT = 640, 480
# camera model name -> params (focal FOCAL_PX, principal point at the image centre, mild distortion)
CAMERA_PARAMS = {
    "SIMPLE_PINHOLE": (FOCAL_PX, 320.0, 240.0),
    "PINHOLE": (FOCAL_PX, FOCAL_PX * 1.01, 320.0, 240.0),
    "SIMPLE_RADIAL": (FOCAL_PX, 320.0, 240.0, 0.05),
    "RADIAL": (FOCAL_PX, 320.0, 240.0, 0.05, -0.01),
    "OPENCV": (FOCAL_PX, FOCAL_PX * 1.01, 320.0, 240.0, 0.05, -0.01, 1e-3, -1e-3),
}


def project(f: np.ndarray, model: str, params) -> np.ndarray:
    """Unit bearings (z > 0) -> COLMAP pixels of a camera of CAMERA_PARAMS' models."""
    cam = ColmapCamera(0, MODEL_IDS[model], WIDTH, HEIGHT, tuple(params))
    p = cam.named_params()
    xy = distort_radtan(f[:, :2] / f[:, 2:3], radtan_coeffs(p))
    return np.column_stack([p["fx"] * xy[:, 0] + p["cx"], p["fy"] * xy[:, 1] + p["cy"]])


def instances(num_pairs: int, seed: int = 0, num_points: int = 50, outlier_ratio: float = 0.2,
              sigma_px: float = 0.5, fov_deg: float = 60.0):
    """Seeded synthetic instances (seed + k for pair k)."""
    return [make_instance(seed + k, num_points=num_points, sigma_px=sigma_px, fov_deg=fov_deg,
                          outlier_ratio=outlier_ratio, translation=1.0) for k in range(num_pairs)]


def write_database(path, insts, models=tuple(CAMERA_PARAMS)) -> list[int]:
    """A COLMAP database (sqlite3, COLMAP's schema) of the instances; returns their pair ids."""
    path = Path(path)
    conn = sqlite3.connect(str(path))
    pids = []
    try:
        with conn:
            create_tables(conn)
            for k, inst in enumerate(insts):
                model = models[k % len(models)]
                params = CAMERA_PARAMS[model]
                cam = write_camera(conn, MODEL_IDS[model], WIDTH, HEIGHT, params)
                ids = [write_image(conn, f"pair{k:05d}_{v}.png", cam) for v in (1, 2)]
                order = np.random.default_rng(k).permutation(len(inst.f1))  # keypoint order != match order
                for i, f in zip(ids, (inst.f1, inst.f2[order])):
                    write_keypoints(conn, i, project(f, model, params))
                inv = np.argsort(order)
                pids.append(write_matches(conn, ids[0], ids[1], np.column_stack([np.arange(len(inst.f1)), inv])))
    finally:
        conn.close()
    return pids


def bearing_tasks(insts, first_id: int = 0) -> list[PairTask]:
    """Pair tasks straight from the instances' bearings (no database)."""
    return [PairTask(first_id + k, 2 * k + 1, 2 * k + 2, f"pair{k}_1", f"pair{k}_2", i.f1, i.f2)
            for k, i in enumerate(insts)]
