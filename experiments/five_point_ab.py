"""The batched 5-point solver's time per sample, this checkout against a base commit, side by side.

    .venv/bin/python experiments/five_point_ab.py --base COMMIT [--samples 2000] [--rounds 5]

2000 random minimal samples of a 500-match scene with 30% outliers (sigma 1 px at f = 800 px, FOV
60 deg, baseline 0.5 m: the robust comparison with PoseLib), solved by
robust.five_point.five_point_batch in one call; each tree in its own process per round (rounds
alternate), the fastest of 7 calls after a warm-up. Prints per round and the median over rounds of
the microseconds per sample, and the number of real roots found (equal trees find the same roots).
"""
from __future__ import annotations

import argparse

import numpy as np

from trees import base_and_this, run_in_tree

CHILD = r'''
import json, sys, time
import numpy as np
import relpose_ros
from relpose_ros import single_threaded_blas
from relpose_ros.data.synthetic import make_instance
from relpose_ros.robust.five_point import five_point_batch
single_threaded_blas()
B = int(sys.argv[1])
inst = make_instance(3, num_points=500, sigma_px=1.0, outlier_ratio=0.3, focal_px=800.0, fov_deg=60.0,
                     translation=0.5)
rng = np.random.default_rng(0)
idx = np.array([rng.choice(500, 5, replace=False) for _ in range(B)])
f1, f2 = np.ascontiguousarray(inst.f1[idx]), np.ascontiguousarray(inst.f2[idx])
five_point_batch(f1[:3], f2[:3])
ts = []
for _ in range(7):
    t0 = time.perf_counter()
    Es, valid = five_point_batch(f1, f2)
    ts.append(time.perf_counter() - t0)
print(json.dumps({"file": relpose_ros.__file__, "us": 1e6 * min(ts) / B, "roots": int(valid.sum())}))
'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    with base_and_this(args.base) as trees:
        us = {label: [] for label in trees}
        roots = {}
        for r in range(args.rounds):
            for label, tree in trees.items():
                out = run_in_tree(tree, CHILD, args.samples)
                us[label].append(out["us"])
                roots[label] = out["roots"]
            print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1]:.2f} us" for k, v in us.items()), flush=True)
    med = {k: float(np.median(v)) for k, v in us.items()}
    for k in us:
        print(f"{k:>22s}: {med[k]:.2f} us per sample (median of {args.rounds}), {roots[k]} real roots")
    base_label, this_label = list(med)
    print(f"ratio this/base: {med[this_label] / med[base_label]:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
