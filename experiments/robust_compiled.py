"""Robust path, compiled: this checkout against a base commit and PoseLib, side by side in one run.

    .venv/bin/python experiments/robust_compiled.py --base 2e9d33f [--instances 20] [--rounds 4] \
        [--bags BAG ...] [--bag-focal-px 517] [--poselib-px 1 3]

Synthetic: `--instances` seeded scenes of 500 matches with 30% outliers (sigma 1 px at f = 800 px,
FOV 60 deg, baseline 0.5 m, depths 1-4 m). Real: every pair of the bags (relpose_record_tum), focal
`--bag-focal-px`. Each estimator solves all pairs in its own child process, alternating in rounds
so machine load hits all alike: ours = solve_relative_pose(f1, f2, robust="ransac", focal_px=f,
threshold_px=1) (certified solve on the consensus, Sampson refinement; the published pose) with
PYTHONPATH at the base tree or this checkout, PoseLib = poselib.estimate_relative_pose at each
`--poselib-px` threshold (default 1 px; its best on these scenes is 3 px, docs/accuracy.md).
Prints per estimator the median time per solve and the
median rotation / translation-direction error against ground truth (a missing pose counts 180 deg)
and the minimal samples drawn (ours: res.info["ransac_iterations"]; PoseLib: info["iterations"]).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

import numpy as np

from trees import base_and_this, run_in_tree

CHILD = r'''
import inspect, json, sys, time
import numpy as np
import relpose_ros
from relpose_ros import single_threaded_blas
single_threaded_blas()
data = np.load(sys.argv[1])
mode, focal, px = sys.argv[2], json.loads(sys.argv[3]), float(sys.argv[4])
if mode == "poselib":
    import poselib
    from relpose_ros.bench.methods import opencv_to_ours
    cam = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
    def solve(f1, f2, f):  # every bearing of these pairs is in front of both cameras
        p1, p2 = f1[:, :2] / f1[:, 2:], f2[:, :2] / f2[:, 2:]
        pose, info = poselib.estimate_relative_pose(p1, p2, cam, cam, {"max_epipolar_error": px / f}, {})
        R, t = opencv_to_ours(np.asarray(pose.R), np.asarray(pose.t))
        return (R, t, info["iterations"]) if info["num_inliers"] >= 5 else (None, None, info["iterations"])
else:
    from relpose_ros.core import solve_relative_pose
    def solve(f1, f2, f):
        res = solve_relative_pose(f1, f2, robust="ransac", focal_px=f, threshold_px=1.0)
        return res.R, res.t, res.info.get("ransac_iterations", 0)
solve(data["f1_0"], data["f2_0"], focal[0])  # warm-up (imports, cached kernels)
ts, poses, samples = [], [], []
for k in range(int(data["count"])):
    f1, f2 = data[f"f1_{k}"], data[f"f2_{k}"]
    t0 = time.perf_counter(); R, t, n = solve(f1, f2, focal[k]); ts.append(time.perf_counter() - t0)
    poses.append(None if R is None else [np.asarray(R).tolist(), np.asarray(t).tolist()])
    samples.append(int(n))
print(json.dumps({"file": relpose_ros.__file__, "times": ts, "poses": poses, "samples": samples}))
'''


def synthetic_pairs(n: int):
    from relpose_ros.data.synthetic import make_instance

    insts = [make_instance(s, num_points=500, sigma_px=1.0, fov_deg=60.0, translation=0.5, min_depth=1.0,
                           max_depth=4.0, outlier_ratio=0.3) for s in range(n)]
    return [(i.f1, i.f2, i.R, i.t, 800.0) for i in insts]


def bag_pairs(bags, focal: float):
    from relpose_ros.data.bags import read_matches_bag

    return [(f.f1, f.f2, f.R, f.t, focal) for bag in bags for f in read_matches_bag(bag) if f.R is not None]


def errors(poses, pairs):
    from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg

    rot, tdir = [], []
    for pose, (_, _, R, t, _) in zip(poses, pairs):
        if pose is None:
            rot.append(180.0)
            tdir.append(180.0)
            continue
        rot.append(rotation_angle_deg(np.asarray(pose[0]), R))
        tdir.append(direction_angle_deg(np.asarray(pose[1]), t))
    return float(np.median(rot)), float(np.median(tdir)), sum(p is None for p in poses)


def measure(label: str, pairs, trees: dict, rounds: int, poselib_px=(1.0,)) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "pairs.npz")
        arrays = {f"f{v}_{k}": p[v - 1] for k, p in enumerate(pairs) for v in (1, 2)}
        np.savez(npz, count=len(pairs), **arrays)
        focal = json.dumps([p[4] for p in pairs])
        runs = [(k, tree, 1.0) for k, tree in trees.items()]
        runs += [(f"poselib {px:g} px", trees["this checkout"], px) for px in poselib_px]
        times, poses, samples = {k: [] for k, _, _ in runs}, {}, {}
        for r in range(rounds):
            for k, tree, px in (runs if r % 2 == 0 else runs[::-1]):
                out = run_in_tree(tree, CHILD, npz, "poselib" if k.startswith("poselib") else "ours", focal, px)
                times[k] += out["times"]
                poses[k], samples[k] = out["poses"], out["samples"]
            print(f"{label}: round {r + 1}/{rounds}", file=sys.stderr)
    print(f"\n{label}: {len(pairs)} pairs, {rounds} rounds")
    print("| estimator | median time [ms] | rotation error median [deg] | t-direction error median [deg] | "
          "no pose | minimal samples median (range) |")
    print("|---|---|---|---|---|---|")
    for k in times:
        rot, tdir, missing = errors(poses[k], pairs)
        n = samples[k]
        print(f"| {k} | {1e3 * np.median(times[k]):.1f} | {rot:.3f} | {tdir:.2f} | {missing} | "
              f"{int(np.median(n))} ({min(n)}-{max(n)}) |")
    base = next(k for k in times if k.startswith("base"))
    this = np.median(times["this checkout"])
    ratios = ", ".join(f"this/{k} {this / np.median(times[k]):.3f}" for k in times if k.startswith("poselib"))
    print(f"time ratio this/base {this / np.median(times[base]):.3f}, {ratios}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="commit to compare against")
    p.add_argument("--instances", type=int, default=20, help="synthetic scenes (0: none)")
    p.add_argument("--rounds", type=int, default=4, help="rounds, alternating the estimators")
    p.add_argument("--bags", nargs="*", default=[], help="bags recorded by relpose_record_tum")
    p.add_argument("--bag-focal-px", type=float, default=517.0, help="focal length of the bags' camera")
    p.add_argument("--poselib-px", type=float, nargs="+", default=[1.0], help="PoseLib thresholds (pixels)")
    args = p.parse_args(argv)
    with base_and_this(args.base) as trees:
        if args.instances:
            measure("synthetic, 500 matches, 30% outliers", synthetic_pairs(args.instances), trees, args.rounds,
                    args.poselib_px)
        if args.bags:
            measure(f"real pairs of {' '.join(args.bags)}", bag_pairs(args.bags, args.bag_focal_px), trees,
                    args.rounds, args.poselib_px)
    return 0


if __name__ == "__main__":
    sys.exit(main())
