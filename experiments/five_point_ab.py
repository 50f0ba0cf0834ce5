"""The batched 5-point solver's time per sample, this checkout against a base commit, side by side.

    .venv/bin/python experiments/five_point_ab.py --base COMMIT [--samples 2000] [--rounds 5] [--accuracy]

2000 random minimal samples of a 500-match scene with 30% outliers (sigma 1 px at f = 800 px, FOV
60 deg, baseline 0.5 m: the robust comparison with PoseLib), solved by
robust.five_point.five_point_batch in one call; each tree in its own process per round (rounds
alternate), the fastest of 7 calls after a warm-up. Prints per round and the median over rounds of
the microseconds per sample, and the number of real roots found (equal trees find the same roots).
--accuracy: instead, per scene (the seed default at FOV 100 deg, FOV 150 deg, a pure rotation, T 0.1 mm
at FOV 150 deg; 30 seeds x 200 samples of 100 pairs each), each root's residual |2 E E^T E - tr(E E^T) E|_max
+ |det E| + max_i |f1_i^T E f2_i| on its own 5 pairs (unit E): the roots, how many exceed 1e-6, the
99th percentile and the maximum, per tree.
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

ACCURACY_CHILD = r'''
import json
import numpy as np
import relpose_ros
from relpose_ros import single_threaded_blas
from relpose_ros.data.synthetic import make_instance
from relpose_ros.robust.consensus import draw_samples
from relpose_ros.robust.five_point import five_point_batch
single_threaded_blas()
SCENES = {"seed default": {}, "FOV 150": dict(sigma_px=0.5, fov_deg=150.0),
          "pure rotation": dict(sigma_px=0.5, translation=0.0),
          "T 0.1 mm, FOV 150": dict(sigma_px=0.5, fov_deg=150.0, translation=1e-4)}
out = {"file": relpose_ros.__file__}
for name, cfg in SCENES.items():
    res = []
    for s in range(30):
        inst = make_instance(s, 100, **cfg)
        idx = draw_samples(np.random.default_rng(s), 100, 200, 5)
        f1, f2 = np.ascontiguousarray(inst.f1[idx]), np.ascontiguousarray(inst.f2[idx])
        Es, valid = five_point_batch(f1, f2)
        for b, p in zip(*np.nonzero(valid)):
            E = Es[b, p]
            res.append(np.abs(2 * E @ E.T @ E - np.trace(E @ E.T) * E).max() + abs(np.linalg.det(E))
                       + np.abs(np.einsum("ni,ij,nj->n", f1[b], E, f2[b])).max())
    r = np.array(res)
    out[name] = [len(r), int((r > 1e-6).sum()), float(np.quantile(r, 0.99)), float(r.max())]
print(json.dumps(out))
'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--accuracy", action="store_true")
    args = ap.parse_args(argv)
    if args.accuracy:
        return accuracy(args.base)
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


def accuracy(base: str) -> int:
    with base_and_this(base) as trees:
        outs = {label: run_in_tree(tree, ACCURACY_CHILD) for label, tree in trees.items()}
    print("| scene | tree | roots | residual > 1e-6 | p99 | max |\n|---|---|---|---|---|---|")
    for scene in next(iter(outs.values())):
        if scene == "file":
            continue
        for label, out in outs.items():
            n, big, p99, mx = out[scene]
            print(f"| {scene} | {label} | {n} | {big} | {p99:.1e} | {mx:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
