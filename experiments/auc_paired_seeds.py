"""Is an AUC difference between ours and PoseLib larger than the seed noise? Paired over many seeds.

    .venv/bin/python experiments/auc_paired_seeds.py [--instances 200] [--cells T=0.015 ...] [--threshold-px 1 3]

The accuracy grids' cells (relpose_ros.bench.sweeps, the same instances and contexts as
`relpose_bench --accuracy`), `auto+ransac` (the default refined solve) and PoseLib
`estimate_relative_pose` on every instance at every threshold. Printed per cell and threshold: pose
AUC@5/10/20 [%] of both (the bench's pose_err_deg: max of rotation and t-direction error, a failure
a miss), their difference and its 95% paired-bootstrap interval (instances resampled with
replacement, the same draw for both methods), and the medians of the pose error. With few instances
under 5 deg (small baselines), AUC@5 over 40 seeds moves by several points from one seed set to the
next; this tells whether a gap is the estimator or the draw.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from relpose_ros import single_threaded_blas
from relpose_ros.bench.methods import POSELIB, build
from relpose_ros.bench.metrics import pose_auc
from relpose_ros.bench.sweeps import accuracy_cells, cell_label, run_accuracy

OURS = "auto+ransac"
THRESHOLDS = (5.0, 10.0, 20.0)


def paired_interval(a: np.ndarray, b: np.ndarray, threshold: float, draws: int, rng) -> tuple:
    """(AUC(a) - AUC(b), 2.5 and 97.5 percentiles of it over paired bootstrap resamples), percent."""
    auc = lambda e: 100.0 * pose_auc(e, [threshold])[0]  # noqa: E731
    idx = rng.integers(0, len(a), size=(draws, len(a)))
    diffs = np.array([auc(a[i]) - auc(b[i]) for i in idx])
    return auc(a) - auc(b), float(np.percentile(diffs, 2.5)), float(np.percentile(diffs, 97.5))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--grids", nargs="+", default=["baseline", "narrow_fov"])
    ap.add_argument("--cells", nargs="*", default=["T=0.015"],
                    help="keep the cells whose label starts with one of these ('T=0.015', 'FOV=20'); none: all")
    ap.add_argument("--threshold-px", type=float, nargs="+", default=[1.0, 3.0])
    ap.add_argument("--draws", type=int, default=2000)
    args = ap.parse_args(argv)
    single_threaded_blas()
    cells = [(g, c) for g, c in accuracy_cells(args.grids)
             if not args.cells or any(cell_label(dict(c, grid=g)).startswith(p) for p in args.cells)]
    rows = run_accuracy(build([OURS, POSELIB]), cells, args.instances, threshold_px=args.threshold_px)
    err = collections.defaultdict(dict)
    for r in rows:
        err[(cell_label(r), r["threshold_px"])].setdefault(r["method"], []).append(float(r["pose_err_deg"]))
    rng = np.random.default_rng(0)
    print(f"\n{args.instances} instances per cell; AUC [%] ours / PoseLib, difference [95% paired bootstrap]\n")
    heads = " | ".join(f"AUC@{t:g}" for t in THRESHOLDS)
    print(f"| cell | threshold | {heads} | pose error median ours / PoseLib [deg] |")
    print("|---|---|" + "---|" * (len(THRESHOLDS) + 1))
    for (cell, th), by in err.items():
        a, b = np.array(by[OURS]), np.array(by[POSELIB])
        cols = []
        for t in THRESHOLDS:
            d, lo, hi = paired_interval(a, b, t, args.draws, rng)
            ours, peer = 100 * pose_auc(a, [t])[0], 100 * pose_auc(b, [t])[0]
            cols.append(f"{ours:.1f} / {peer:.1f}, {d:+.1f} [{lo:+.1f}, {hi:+.1f}]")
        print(f"| {cell} | {th:g} px | " + " | ".join(cols) + f" | {np.median(a):.2f} / {np.median(b):.2f} |")


if __name__ == "__main__":
    main()
