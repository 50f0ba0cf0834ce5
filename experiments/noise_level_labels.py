"""The diagnostics behind docs/robust.md and docs/accuracy.md, "A threshold at the noise level" /
"The consensus window": why the labels failed with the threshold at the noise level, on this code.

    .venv/bin/python experiments/noise_level_labels.py --seeds 8

N 100, 1 px noise, f 800 px, threshold 1 px, FOV 60 deg, depth 1-4 m, robust="ransac". Per seed:
planar (T 0.2 m, 0% / 30% outliers): status, rotation error, planar F and its threshold, and the
rotation errors of the homography's decompositions before and after the algebraic LM (the LM can
carry the true one into the optimum's basin); T 1.5 cm: for the instances labelled pure_rotation, the
parallax F as a fraction of its threshold and the same statistic at the ground-truth pose on all pairs.
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.degeneracy.planar import homography_dlt
from relpose_ros.geometry.residuals import rotation_sq
from relpose_ros.geometry.so3 import kabsch, rotation_angle_deg
from relpose_ros.local import sampson
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import validate_bearings

SCENE = dict(fov_deg=60, min_depth=1, max_depth=4)
FOCAL = 800.0


def planar_rows(seeds: int, outliers: float):
    for s in range(seeds):
        i = make_instance(s, 100, 1.0, translation=0.2, planar=True, outlier_ratio=outliers, **SCENE)
        r = solve_relative_pose(i.f1, i.f2, robust="ransac", focal_px=FOCAL)
        m = r.inliers if r.inliers_certified is None else r.inliers_certified
        p = validate_bearings(i.f1[m], i.f2[m])
        H = homography_dlt(p.essential_data)
        _, Rs, ts, _ = cv2.decomposeHomographyMat(H / np.cbrt(np.linalg.det(H)), np.eye(3))
        dec = [(rotation_angle_deg(Rh, i.R), rotation_angle_deg(refine_lm_essential(p.essential_data, Rh,
                                                                                    th.ravel())[0], i.R))
               for Rh, th in zip(Rs[::2], ts[::2])]
        F, q = r.info.get("planar_F", np.nan), r.info.get("planar_F_threshold", np.nan)
        print(f"planar {outliers:.0%} seed {s}: {r.status:10s} error {rotation_angle_deg(r.R, i.R):.2f} deg, "
              f"planar F {F:.3g} (threshold {q:.3g}, mismatches set aside {r.info.get('homography_outliers', 0)}); "
              "decompositions -> LM: " + ", ".join(f"{a:.2f} -> {b:.2f}" for a, b in dec))


def small_baseline_rows(seeds: int):
    for s in range(seeds):
        i = make_instance(s, 100, 1.0, translation=0.015, **SCENE)
        r = solve_relative_pose(i.f1, i.f2, robust="ransac", focal_px=FOCAL)
        if r.status != "pure_rotation":
            continue
        n = len(i.f1)
        s_rot = rotation_sq(i.f1, i.f2, kabsch(i.f1, i.f2, np.ones(n))).sum()
        e = sampson.residuals(i.f1, i.f2, i.R, i.t)
        F_true = (s_rot / (2 * (2 * n - 3))) / ((e ** 2).sum() / n)
        ratio = r.info["parallax_F"] / r.info["parallax_F_threshold"]
        print(f"T 1.5 cm seed {s}: pure_rotation, parallax F / threshold {ratio:.2f}; "
              f"at the ground truth on all pairs F {F_true:.2f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=8)
    a = p.parse_args(argv)
    for outliers in (0.0, 0.3):
        planar_rows(a.seeds, outliers)
    small_baseline_rows(5 * a.seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
