"""The default robust solve (robust="ransac", refined) of this checkout against a base commit:
per-solve time at N = 100 and every published field on seed sweeps.

    .venv/bin/python experiments/robust_same_results.py --base 7186634 [--seeds 100] [--rounds 4] [--base-tree DIR]

Timing: seeds 0..39 at N = 100 outlier-free (the node benchmark's input is seed 0), rounds
alternating the trees, each tree in its own process (experiments/trees.py), median per solve.
Results: on each sweep (N = 100 outlier-free; N = 300 with 30 % outliers at f = 500 px; pure
rotations; N = 500, 30 % outliers, sigma 1 px at f = 800 px, FOV 60 deg, baseline 0.5 m), per seed the
status, certified flag, inlier masks, R, t, the certified pose, cost, lower bound, covariance and
the support test's log10 NFA. Printed: how many seeds differ in status / inliers, and the largest
difference of each float field (0 = bitwise identical), plus the rotation / translation errors
against the ground truth (median, degrees) of both trees.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys

from trees import HERE, base_and_this, run_in_tree

CHILD = r'''
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import relpose_ros
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
task, a, b = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
SWEEPS = {"n100": (dict(num_points=100), None),
          "out30": (dict(num_points=300, outlier_ratio=0.3), 500.0),
          "rotation": (dict(num_points=100, translation=0.0), None),
          "out30_f800": (dict(num_points=500, sigma_px=1.0, fov_deg=60.0, translation=0.5, min_depth=1.0,
                              max_depth=4.0, outlier_ratio=0.3, focal_px=800.0), 800.0)}
out = {"file": relpose_ros.__file__}
def solve(i, focal):
    return solve_relative_pose(i.f1, i.f2, robust="ransac", focal_px=focal)
def arr(x):
    return None if x is None else np.asarray(x, float).ravel().tolist()
if task == "time":
    insts = [make_instance(seed=s, num_points=100) for s in range(a, b)]
    solve(insts[0], None)
    ts = []
    for _ in range(3):
        for inst in insts:
            t0 = time.perf_counter()
            solve(inst, None)
            ts.append(time.perf_counter() - t0)
    out["times"] = ts
else:
    kw, focal = SWEEPS[task]
    rows = []
    for s in range(a, b):
        i = make_instance(seed=s, **kw)
        r = solve(i, focal)
        rows.append(dict(status=r.status, certified=bool(r.certified),
                         inliers=None if r.inliers is None else np.flatnonzero(r.inliers).tolist(),
                         inliers_certified=None if r.inliers_certified is None
                         else np.flatnonzero(r.inliers_certified).tolist(),
                         R=arr(r.R), t=arr(r.t), Rc=arr(r.R_certified), tc=arr(r.t_certified),
                         cost=r.cost, lower_bound=r.lower_bound, cov=arr(r.covariance),
                         nfa=r.info.get("support_log10_nfa"), R_gt=arr(i.R), t_gt=arr(i.t)))
    out["rows"] = rows
print(json.dumps(out))
'''
FLOATS = ("R", "t", "Rc", "tc", "cost", "lower_bound", "cov", "nfa")


def _maxdiff(x, y) -> float:
    import numpy as np

    if x is None or y is None:
        return 0.0 if x is None and y is None else float("inf")
    x, y = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))
    if x.shape != y.shape:
        return float("inf")
    both_nan = np.isnan(x) & np.isnan(y)
    return float(np.max(np.where(both_nan, 0.0, np.abs(x - y)), initial=0.0))


def _errors(rows):
    """(median rotation error, median translation direction error) in degrees vs the ground truth."""
    import numpy as np

    rot, tra = [], []
    for r in rows:
        if r["R"] is None:
            continue
        R, G = np.reshape(r["R"], (3, 3)), np.reshape(r["R_gt"], (3, 3))
        rot.append(np.degrees(np.arccos(np.clip((np.trace(R.T @ G) - 1) / 2, -1, 1))))
        t, g = np.asarray(r["t"]), np.asarray(r["t_gt"])
        if np.linalg.norm(g) > 0:
            tra.append(np.degrees(np.arccos(np.clip(t @ g / np.linalg.norm(g), -1, 1))))
    return float(np.median(rot)), float(np.median(tra)) if tra else float("nan")


@contextlib.contextmanager
def _trees(commit: str, base_tree: str | None):
    if base_tree is None:
        with base_and_this(commit) as trees:
            yield trees
        return
    head = subprocess.run(["git", "-C", base_tree, "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    if not head.startswith(commit):
        raise SystemExit(f"{base_tree} is at {head}, not {commit}")
    yield {"base " + commit: os.path.abspath(base_tree), "this checkout": HERE}


def main(argv=None) -> int:
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="commit to compare against")
    p.add_argument("--seeds", type=int, default=100, help="seeds per result sweep")
    p.add_argument("--rounds", type=int, default=4, help="timing rounds, alternating the trees")
    p.add_argument("--base-tree", help="an existing checkout of --base to use (keeps its compiled kernels "
                                       "between runs) instead of a temporary worktree")
    args = p.parse_args(argv)
    with _trees(args.base, args.base_tree) as trees:
        times = {k: [] for k in trees}
        for r in range(args.rounds):
            for k, tree in (trees.items() if r % 2 == 0 else reversed(list(trees.items()))):
                times[k] += run_in_tree(tree, CHILD, "time", 0, 40)["times"]
        for k in trees:
            print(f"{k:>22}: robust solve N=100 median {1e6 * float(np.median(times[k])):.0f} us")
        base, this = trees.values()
        ratio = float(np.median(times["this checkout"]) / np.median(times["base " + args.base]))
        print(f"time ratio this/base: {ratio:.3f}\n")
        print("| sweep | seeds | status differs | inliers differ | largest float difference "
              "(R, t, R_c, t_c, cost, bound, covariance, log10 NFA) | rot / t error deg, base vs this |")
        print("|---|---|---|---|---|---|")
        for sweep in ("n100", "out30", "rotation", "out30_f800"):
            a = run_in_tree(base, CHILD, sweep, 0, args.seeds)["rows"]
            b = run_in_tree(this, CHILD, sweep, 0, args.seeds)["rows"]
            status = sum(x["status"] != y["status"] or x["certified"] != y["certified"] for x, y in zip(a, b))
            inl = sum(x["inliers"] != y["inliers"] or x["inliers_certified"] != y["inliers_certified"]
                      for x, y in zip(a, b))
            diffs = ", ".join(f"{max(_maxdiff(x[f], y[f]) for x, y in zip(a, b)):.1g}" for f in FLOATS)
            ea, eb = _errors(a), _errors(b)
            print(f"| {sweep} | {len(a)} | {status} | {inl} | {diffs} | "
                  f"{ea[0]:.4f} / {ea[1]:.3f} vs {eb[0]:.4f} / {eb[1]:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
