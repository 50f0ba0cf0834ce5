"""Time of the default robust solve (robust="ransac", refined) where t is weakly determined or absent,
this checkout against a base commit: the node benchmark's input, small baselines and pure rotations.

    .venv/bin/python experiments/small_baseline_timing.py --base a7f2e37 [--instances 40] [--rounds 2]

Inputs: make_instance(0) at N = 100 (relpose_bench node's default input: a 3.3 cm baseline at depth
1-8 m), and T = 1.5 cm and 5 cm (N 100, sigma 1 px, f 800 px, FOV 60 deg, depth 1-4 m, seeds
0..instances-1), where the robust solve also searches for a second basin of the geometric cost, and
T = 5 mm and 0 (pure rotations, labelled pure_rotation).
Rounds alternate the trees, each tree in its own process (experiments/trees.py). Printed per round and
tree: the median and mean per solve (the mean includes the rare solves whose certificate falls back to
the SDP), then the ratio of the medians over all rounds.
"""
from __future__ import annotations

import argparse

import numpy as np

from trees import base_and_this, run_in_tree

CHILD = r'''
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import relpose_ros
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
n = int(sys.argv[1])
common = dict(num_points=100, sigma_px=1.0, fov_deg=60, min_depth=1, max_depth=4, focal_px=800.0)
cells = {"node input (seed 0)": [(make_instance(0, num_points=100), None)] * 10,
         "T 1.5 cm": [(make_instance(s, translation=0.015, **common), 800.0) for s in range(n)],
         "T 5 cm": [(make_instance(s, translation=0.05, **common), 800.0) for s in range(n)],
         "T 5 mm": [(make_instance(s, translation=0.005, **common), 800.0) for s in range(n)],
         "pure rotation": [(make_instance(s, translation=0.0, **common), 800.0) for s in range(n)]}
out = {"file": relpose_ros.__file__}
for name, cases in cells.items():
    for inst, f in cases[:2]:
        solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=f)  # warm-up, compiled cache
    ts = []
    for inst, f in cases:
        t0 = time.perf_counter()
        solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=f)
        ts.append(time.perf_counter() - t0)
    out[name] = ts
print(json.dumps(out))
'''


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", required=True)
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    times: dict = {}
    with base_and_this(args.base) as trees:
        for r in range(args.rounds):
            for label, tree in trees.items():
                out = run_in_tree(tree, CHILD, args.instances)
                for cell, ts in out.items():
                    if cell == "file":
                        continue
                    times.setdefault(cell, {}).setdefault(label, []).extend(ts)
                    print(f"round {r + 1} {label:>16s} {cell:>20s}: median {1e3 * np.median(ts):6.2f} ms, "
                          f"mean {1e3 * np.mean(ts):6.2f} ms", flush=True)
        labels = list(trees)
    print("\n| input | " + " | ".join(f"{lb} median" for lb in labels) + " | ratio this/base |\n|---|---|---|---|")
    for cell, by in times.items():
        med = [1e3 * np.median(by[lb]) for lb in labels]
        print(f"| {cell} | {med[0]:.2f} ms | {med[1]:.2f} ms | {med[1] / med[0]:.3f} |")


if __name__ == "__main__":
    main()
