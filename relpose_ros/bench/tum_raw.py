"""TUM raw-match figure in-process: ours (ransac) vs OpenCV on the recorder's matches.

    relpose_bench tum-raw --data SEQ                  # SEQ: a TUM sequence folder, e.g. freiburg1_xyz
    relpose_bench tum-raw --data SEQ --weights scale --seeds 0 1 2 3
    relpose_bench tum-raw --data SEQ --gt-offsets -0.03 -0.02 -0.01 0

Matches come from relpose_ros.data.tum.match_pairs, i.e. what `relpose_record_tum --step 5` writes
(same detector / ratio / weights options), without the bag round trip. Each pair is solved with
solve_relative_pose(f1, f2, method, weights, robust="ransac") for every --threshold and --seeds, and with OpenCV
findEssentialMat (USAC_ACCURATE and classic RANSAC, --cv-threshold in normalized units, the
relpose_bench adapters) + recoverPose on the same bearings. Ground truth is used only for scoring.

--gt-offsets is a diagnostic of the reference, not of the estimators: it re-scores the same
estimates (seed 0, first threshold) against ground truth interpolated at image stamp + offset (s).
"""
from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from relpose_ros.bench.methods import make_opencv
from relpose_ros.core import solve_relative_pose
from relpose_ros.data import tum
from relpose_ros.data.features import DETECTORS, WEIGHTINGS
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.robust.options import RobustOptions


def _summary(errs) -> str:
    e = np.asarray(errs)
    return f"median {np.median(e):.3f} deg, p90 {np.percentile(e, 90):.3f}, max {e.max():.3f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="relpose_bench tum-raw", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="TUM sequence folder (rgb.txt, groundtruth.txt, rgb/)")
    p.add_argument("--step", type=int, default=5)
    p.add_argument("--detector", choices=DETECTORS, default="sift")
    p.add_argument("--ratio", type=float, default=0.8)
    p.add_argument("--max-features", type=int, default=2000)
    p.add_argument("--weights", choices=WEIGHTINGS, default="none")
    p.add_argument("--method", default="auto")
    p.add_argument("--threshold", type=float, nargs="+", default=[RobustOptions.threshold])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--cv-threshold", type=float, default=1.5e-3)
    p.add_argument("--gt-offsets", type=float, nargs="*", default=[])
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    seq = tum.load_sequence(a.data)
    pairs = tum.frame_pairs(len(seq.stamps), a.step)
    fr = tum.match_pairs(seq, tum.camera_for(a.data), pairs, a.detector, a.ratio, a.max_features,
                         None, weights=a.weights)
    n = [len(f.f1) for f in fr]
    print(f"# {len(fr)} pairs, {min(n)}-{max(n)} (median {int(np.median(n))}) matches; {a.detector} "
          f"ratio {a.ratio} max {a.max_features} weights {a.weights}; matching {time.perf_counter() - t0:.1f} s")
    estimates = {}
    for th in a.threshold:
        for seed in a.seeds:
            errs, times, Rs = [], [], []
            for f in fr:
                res = solve_relative_pose(f.f1, f.f2, a.method, f.weights, robust="ransac",
                                          robust_options=RobustOptions(threshold=th, seed=seed))
                errs.append(rotation_angle_deg(res.R, f.R))
                times.append(res.solve_time_s)
                Rs.append(res.R)
            estimates.setdefault(f"ours ransac+{a.method}", Rs)
            print(f"ours ransac+{a.method} threshold {th:.2e} seed {seed}: {_summary(errs)}; "
                  f"{1e3 * np.median(times):.1f} ms median")
    for name in ("opencv", "opencv-ransac"):
        m = make_opencv(name, a.cv_threshold)
        outs = [m.run(f.f1, f.f2) for f in fr]
        errs = [rotation_angle_deg(o.R, f.R) if o.R is not None else 180.0 for o, f in zip(outs, fr)]
        estimates[name] = [o.R for o in outs]
        print(f"{name} threshold {a.cv_threshold:.2e}: {_summary(errs)}")
    if a.gt_offsets:
        gt = np.loadtxt(Path(a.data) / "groundtruth.txt", comments="#")
        print("# ground truth interpolated at image stamp + offset (diagnostic of the reference)")
        for off in a.gt_offsets:
            T = tum.interpolate_poses(gt, seq.stamps + off)
            row = []
            for name, Rs in estimates.items():
                e = [rotation_angle_deg(R, (np.linalg.inv(T[i]) @ T[j])[:3, :3]) if R is not None else 180.0
                     for R, (i, j) in zip(Rs, pairs)]
                row.append(f"{name} {np.median(e):.3f}")
            print(f"offset {1e3 * off:+.0f} ms: median rot err " + " | ".join(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
