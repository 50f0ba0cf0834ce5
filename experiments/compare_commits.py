"""Side-by-side check that a change kept behaviour and speed: this checkout against another commit.

    .venv/bin/python experiments/compare_commits.py --base 565ca01 [--instances 300] [--soundness 200]

The base commit is checked out as a git worktree in a temporary folder; both trees are measured
through the public API only (relpose_ros.core.solve_relative_pose), each in its own child process
with PYTHONPATH pointing at its tree, alternating in rounds so machine load hits both alike.
Printed per tree: median `fast` time at N = 100 (seeded instances of the seed's default setting),
fractions certified by `fast` and `auto` at the seed default and at sigma 2 px / N 8 / FOV 60, and
the soundness count: `fast` certificates whose cost exceeds the certified `sdp` optimum (must be 0);
with --robust also certified fractions of `auto` at N = 100 and at 30% outliers with ransac.
"""
from __future__ import annotations

import argparse
import sys

from trees import base_and_this, run_in_tree

CHILD = r'''
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import relpose_ros
from relpose_ros.core import solve_relative_pose
try:
    from relpose_ros.data.synthetic import make_instance
except ImportError:
    from relpose_ros.synthetic import make_instance
task, a, b = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
out = {"file": relpose_ros.__file__}
if task == "time":
    insts = [make_instance(seed=s, num_points=100) for s in range(a, b)]
    ts = []
    for inst in insts:
        t0 = time.perf_counter()
        solve_relative_pose(inst.f1, inst.f2, method="fast")
        ts.append(time.perf_counter() - t0)
    out["times"] = ts
elif task == "fractions":
    for name, kw in (("default", {}), ("hard", dict(sigma_px=2.0, num_points=8, fov_deg=60))):
        for m in ("fast", "auto"):
            insts = [make_instance(seed=s, **kw) for s in range(a, b)]
            out[f"{name}_{m}"] = sum(solve_relative_pose(i.f1, i.f2, method=m).certified for i in insts)
elif task == "robust":
    settings = (("n100", dict(num_points=100), None), ("n100_ransac", dict(num_points=100), "ransac"),
                ("out30", dict(num_points=200, outlier_ratio=0.3), "ransac"))
    for name, kw, rob in settings:
        insts = [make_instance(seed=s, **kw) for s in range(a, b)]
        out[name] = sum(solve_relative_pose(i.f1, i.f2, method="auto", robust=rob).certified for i in insts)
elif task == "soundness":
    compared = false = 0
    for s in range(a, b):
        inst = make_instance(seed=s, sigma_px=2.0, num_points=8, fov_deg=60) if s % 2 else make_instance(seed=s)
        ref = solve_relative_pose(inst.f1, inst.f2, method="sdp")
        fast = solve_relative_pose(inst.f1, inst.f2, method="fast")
        if ref.certified and fast.certified:
            compared += 1
            false += fast.cost > ref.cost * (1 + 1e-6) + 1e-9
    out.update(compared=compared, false=false)
print(json.dumps(out))
'''


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="commit to compare against")
    p.add_argument("--instances", type=int, default=300, help="instances for timing and fractions")
    p.add_argument("--soundness", type=int, default=200, help="instances of the soundness check")
    p.add_argument("--rounds", type=int, default=5, help="timing rounds, alternating the trees")
    p.add_argument("--robust", action="store_true",
                   help="also certified fractions at N = 100 (plain and ransac) and at 30%% outliers (ransac)")
    args = p.parse_args(argv)
    import numpy as np

    with base_and_this(args.base) as trees:
        times = {k: [] for k in trees}
        step = max(1, args.instances // args.rounds)
        for r in range(args.rounds):
            for k, tree in (trees.items() if r % 2 == 0 else reversed(list(trees.items()))):
                times[k] += run_in_tree(tree, CHILD, "time", r * step, (r + 1) * step)["times"]
            print(f"timing round {r + 1}/{args.rounds}", file=sys.stderr)
        for k, tree in trees.items():
            fr = run_in_tree(tree, CHILD, "fractions", 0, args.instances)
            sd = run_in_tree(tree, CHILD, "soundness", 0, args.soundness)
            rb = run_in_tree(tree, CHILD, "robust", 0, args.instances) if args.robust else None
            print(f"{k:>22}: fast N=100 median {1e3 * float(np.median(times[k])):.3f} ms | certified "
                  f"default fast {fr['default_fast']}/{args.instances} auto {fr['default_auto']}/{args.instances}"
                  f" | hard fast {fr['hard_fast']}/{args.instances} auto {fr['hard_auto']}/{args.instances}"
                  f" | soundness {sd['false']} false of {sd['compared']} compared"
                  + (f" | certified N=100 {rb['n100']}, N=100 ransac {rb['n100_ransac']}, 30% outliers ransac "
                     f"{rb['out30']} (of {args.instances})" if rb else ""))
        ratio = float(np.median(times["this checkout"]) / np.median(times["base " + args.base]))
        print(f"time ratio this/base: {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
