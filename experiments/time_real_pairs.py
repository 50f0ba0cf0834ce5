"""Time per real pair with robust="ransac": this checkout against another commit, side by side.

    .venv/bin/python experiments/time_real_pairs.py --base 23bcaba --bags BAG [BAG ...] [--focal-px 517]

The pairs of a bag recorded by relpose_record_tum with 300-500 matches are solved by
solve_relative_pose(f1, f2, robust="ransac") in each tree (base: a temporary git worktree), each
in its own child process with PYTHONPATH pointing at its tree, alternating in rounds so machine load
hits both alike; this checkout also gets focal_px / threshold_px when --focal-px is given (the base
takes them only if its solve_relative_pose does). Prints the median time per pair and the ratio.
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
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import relpose_ros
from relpose_ros.core import solve_relative_pose
data = np.load(sys.argv[1])
kw = json.loads(sys.argv[2])
kw = {k: v for k, v in kw.items() if k in inspect.signature(solve_relative_pose).parameters}
ts = []
for k in range(int(data["count"])):
    f1, f2 = data[f"f1_{k}"], data[f"f2_{k}"]
    t0 = time.perf_counter(); solve_relative_pose(f1, f2, robust="ransac", **kw); ts.append(time.perf_counter() - t0)
print(json.dumps({"file": relpose_ros.__file__, "times": ts, "kwargs": sorted(kw)}))
'''


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="commit to compare against")
    p.add_argument("--bags", nargs="+", required=True, help="bags recorded by relpose_record_tum")
    p.add_argument("--pairs", type=int, default=40, help="pairs with 300-500 matches (the first ones)")
    p.add_argument("--rounds", type=int, default=4, help="rounds, alternating the trees")
    p.add_argument("--focal-px", type=float, default=None, help="focal_px for this checkout's solve")
    args = p.parse_args(argv)
    from relpose_ros.data.bags import read_matches_bag

    frames = [f for bag in args.bags for f in read_matches_bag(bag) if 300 <= len(f.f1) <= 500][:args.pairs]
    kw = {} if args.focal_px is None else {"focal_px": args.focal_px, "threshold_px": 1.0}
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "pairs.npz")
        arrays = {f"f{v}_{k}": getattr(f, f"f{v}") for k, f in enumerate(frames) for v in (1, 2)}
        np.savez(npz, count=len(frames), **arrays)
        with base_and_this(args.base) as trees:
            times = {k: [] for k in trees}
            for r in range(args.rounds):
                for k, tree in (trees.items() if r % 2 == 0 else reversed(list(trees.items()))):
                    times[k] += run_in_tree(tree, CHILD, npz, json.dumps(kw))["times"]
                print(f"round {r + 1}/{args.rounds}", file=sys.stderr)
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"{len(frames)} pairs with 300-500 matches from {' '.join(args.bags)}, {args.rounds} rounds; "
          f"this checkout {kw or 'defaults'}")
    for k, v in med.items():
        print(f"{k:>22}: median {1e3 * v:.1f} ms per pair")
    print(f"time ratio this/base: {med['this checkout'] / med['base ' + args.base]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
