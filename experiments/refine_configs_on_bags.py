"""Pose AUC and rotation median of solve_relative_pose(robust="ransac") per configuration on bags:
refine=None, the default refinement, and pixel thresholds 1 / 1.5 / 2 px at --focal-px.

    .venv/bin/python experiments/refine_configs_on_bags.py --bags BAG [BAG ...] [--focal-px 517]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from relpose_ros.bench.metrics import direction_error_deg, pose_auc, rotation_error_deg
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.bags import read_matches_bag


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bags", nargs="+", required=True)
    p.add_argument("--focal-px", type=float, default=517.0)
    a = p.parse_args(argv)
    f = a.focal_px
    cfgs = {"refine=None": dict(refine=None), "refine (angular default)": {},
            "refine, 1 px": dict(focal_px=f), "refine, 1.5 px": dict(focal_px=f, threshold_px=1.5),
            "refine, 2 px": dict(focal_px=f, threshold_px=2.0)}
    print("| bag | configuration | AUC@5 / 10 / 20 [%] | rot med [deg] |\n|---|---|---|---|")
    for bag in a.bags:
        frames = read_matches_bag(bag)
        for name, kw in cfgs.items():
            pose, rot = [], []
            for fr in frames:
                r = solve_relative_pose(fr.f1, fr.f2, robust="ransac", **kw)
                er = rotation_error_deg(r.R, fr.R)
                pose.append(max(er, direction_error_deg(r.t, fr.t)))
                rot.append(er)
            auc = " / ".join(f"{100 * x:.1f}" for x in pose_auc(pose))
            print(f"| {bag.rstrip('/').split('/')[-1]} | {name} | {auc} | {np.median(rot):.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
