"""The second-basin test (degeneracy/basins.py) against a base commit: labels, errors and the honesty of
the published covariance at small baselines, side by side.

    .venv/bin/python experiments/second_basin_labels.py --base 131c38e [--instances 40]
    .venv/bin/python experiments/second_basin_labels.py --hard 200     # this checkout only

N 100, sigma 1 px, f 800 px, FOV 60 deg, depth 1-4 m, robust="ransac", threshold 1 and 3 px, T 1.5 cm
and 5 cm (and T 0.2 m with FOV 20 deg at f 1500 px), 0 and 30% outliers, seeds 0..instances-1. Per tree
and cell: status counts, rotation / t-direction medians, pose AUC@5, how many results are certified
with the truth beyond the published 3 sigma region (rotation chi2_3 or direction chi2_2 at 99.73%), and
how many published poses differ from the base's and are nearer the truth in t-direction.
--hard N: the seed's hard setting (sigma 2 px, N 8, FOV 60, method fast, seeds 0..N-1): every result
the test labels ambiguous, with the errors of both poses and the published covariance's distance to
the truth.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from trees import base_and_this, run_in_tree

CHILD = r'''
import json, sys
import numpy as np, scipy.stats
import relpose_ros
from relpose_ros.bench.coverage import mahalanobis
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
n = int(sys.argv[1])
q3, q2 = scipy.stats.chi2.ppf(0.9973, 3), scipy.stats.chi2.ppf(0.9973, 2)
cells = {}
CELLS = (("T 1.5 cm", 0.015, 60, 800.0), ("T 5 cm", 0.05, 60, 800.0), ("FOV 20, T 0.2 m", 0.2, 20, 1500.0))
for name, T, fov, f in CELLS:
    for frac in (0.0, 0.3):
        for th in (1.0, 3.0):
            rows = []
            for s in range(n):
                i = make_instance(s, 100, 1.0, fov_deg=fov, min_depth=1, max_depth=4, translation=T,
                                  outlier_ratio=frac, focal_px=f)
                r = solve_relative_pose(i.f1, i.f2, robust="ransac", focal_px=f, threshold_px=th)
                beyond = False
                if r.status == "certified":
                    m_rot, m_dir = mahalanobis(r.covariance, r.R, r.t, i.R, i.t)
                    beyond = bool(m_rot > q3 or m_dir > q2)
                rows.append([r.status, rotation_angle_deg(r.R, i.R), direction_angle_deg(r.t, i.t), beyond])
            cells[f"{name}, {frac:.0%} out, {th:g} px"] = rows
print(json.dumps({"file": relpose_ros.__file__, "cells": cells}))
'''


def _summary(rows) -> str:
    from relpose_ros.bench.metrics import pose_auc

    st = collections.Counter(r[0] for r in rows)
    rot, tdir = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    auc = pose_auc(np.maximum(rot, tdir), [5])[0]
    beyond = sum(r[3] for r in rows)
    labels = ", ".join(f"{k} {v}" for k, v in sorted(st.items()))
    return (f"{labels} | rot {np.median(rot):.3f} t-dir {np.median(tdir):.2f} AUC@5 {100 * auc:.1f} | "
            f"certified beyond 3 sigma {beyond}")


def hard(n: int) -> None:
    from relpose_ros.bench.coverage import mahalanobis
    from relpose_ros.core import solve_relative_pose
    from relpose_ros.data.synthetic import make_instance
    from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg

    for s in range(n):
        i = make_instance(seed=s, sigma_px=2.0, num_points=8, fov_deg=60)
        r = solve_relative_pose(i.f1, i.f2, method="fast")
        if "second_basin" not in r.info:
            continue
        Ra, ta = r.alternatives[0]
        m_rot, m_dir = mahalanobis(r.covariance, r.R, r.t, i.R, i.t)
        print(f"seed {s}: {r.info['second_basin']}; published rot / t-dir err {rotation_angle_deg(r.R, i.R):.2f} / "
              f"{direction_angle_deg(r.t, i.t):.1f} deg, alternative {rotation_angle_deg(Ra, i.R):.2f} / "
              f"{direction_angle_deg(ta, i.t):.1f} deg; truth's squared Mahalanobis rot {m_rot:.1f} dir {m_dir:.1f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", help="commit to compare against")
    p.add_argument("--instances", type=int, default=40)
    p.add_argument("--hard", type=int, default=0, help="list the hard setting's ambiguous results instead")
    args = p.parse_args(argv)
    if args.hard:
        hard(args.hard)
        return 0
    if not args.base:
        p.error("--base is required (or --hard N)")
    with base_and_this(args.base) as trees:
        out = {k: run_in_tree(tree, CHILD, args.instances)["cells"] for k, tree in trees.items()}
    base, this = out["base " + args.base], out["this checkout"]
    for cell in this:
        moved = [(a[2], b[2]) for a, b in zip(base[cell], this[cell]) if abs(a[2] - b[2]) > 1e-9]
        print(f"{cell}\n  base: {_summary(base[cell])}\n  this: {_summary(this[cell])}\n"
              f"  published pose moved in {len(moved)}, nearer the truth in t-direction in "
              f"{sum(b < a for a, b in moved)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
