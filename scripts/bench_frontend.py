"""Front-end throughput at 640x480 (frames/s with SIFT and ORB), side by side in one run.

    OPENBLAS_NUM_THREADS=1 flock /tmp/bench.lock .venv/bin/python scripts/bench_frontend.py [--frames 20] [--rounds 2]
    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_frontend.py --accuracy   # + rotation error per camera model

Input: the rendered synthetic sequence (relpose_ros.data.render, distorted 640x480, rgb8) and,
when present, the TUM freiburg1_xyz images (640x480, rgb8). Per frame: decode the Image fields,
convert to gray, detect (2000 features), undistort, match against the previous frame
(relpose_ros.bench.frontend). Results go into docs/frontend.md.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import cv2

from relpose_ros.bench.frontend import format_table, rendered_accuracy, time_frontends
from relpose_ros.data import render, tum

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tum" / "rgbd_dataset_freiburg1_xyz"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--rounds", type=int, default=2, help="passes over the frames (the first frame of a pass is excluded)")
    p.add_argument("--accuracy", action="store_true",
                   help="also: rotation error vs exact ground truth on the rendered sequence, per detector and camera model")
    p.add_argument("--tum", type=Path, default=DATA, help="TUM sequence folder (skipped if missing)")
    a = p.parse_args(argv)
    print(f"cv2 {cv2.__version__}, cv2 threads {cv2.getNumThreads()}, cpus {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.1f}")
    cam = render.default_camera()
    images = [render.encode_gray(f.image, "rgb8") for f in render.render_sequence(a.frames, cam)]
    print(format_table(time_frontends(images, cam, rounds=a.rounds), "synthetic 640x480 (rgb8, plumb_bob)"))
    if a.tum.is_dir():
        seq = tum.load_sequence(a.tum)
        imgs = [cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in seq.images[:a.frames]]
        print(format_table(time_frontends(imgs, tum.camera_for(a.tum).model(), rounds=a.rounds),
                           "TUM freiburg1_xyz 640x480 (rgb8)"))
    if a.accuracy:
        print("rendered sequence, 20 consecutive pairs, solve_relative_pose(robust='ransac', weights=scale)")
        print("| detector | camera model | median / max rotation error (deg) | certified | matches (median) |")
        print("|---|---|---|---|---|")
        for det in ("sift", "orb"):
            for model in ("plumb_bob", "rational_polynomial", "equidistant"):
                r = rendered_accuracy(det, model)
                print(f"| {det} | {model} | {r['median_deg']:.4f} / {r['max_deg']:.4f} | "
                      f"{r['certified']}/{r['pairs']} | {r['matches_median']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
