"""Where a `fast` solve's time goes after compilation: median time of each compiled stage (with its
Python wrapper) on the same instances, against the whole solve_relative_pose(method="fast") in
the same run; the rest is Python glue (validation, result construction, relabelling).

    .venv/bin/python experiments/compiled_breakdown.py [--n 100] [--instances 30]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from relpose_ros import single_threaded_blas
from relpose_ros.certificate.essential16.dual import certify_local
from relpose_ros.certificate.essential16.pipeline import STRICT_MARGIN
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.degeneracy.planar import planar_test
from relpose_ros.degeneracy.pure_rotation import parallax_test
from relpose_ros.geometry.cheirality import cheirality_counts
from relpose_ros.linalg import trace_scale
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_data_matrix, validate_bearings


def _times(fn, reps: int) -> list[float]:
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return ts


def _stage_times(inst, reps: int) -> dict[str, list]:
    p = validate_bearings(inst.f1, inst.f2)
    CE = p.essential_data
    CEs = CE * trace_scale(CE)
    R0, t0 = linear_start(CE)
    R, t, _ = refine_lm_essential(CEs, R0, t0)
    s_epi = parallax_test(p, R, t)["epipolar_sampson_cost"]
    stages = {"validate_bearings": lambda: validate_bearings(inst.f1, inst.f2),
              "C_E": lambda: essential_data_matrix(p.f1, p.f2, p.weights),
              "linear start": lambda: linear_start(CE),
              "LM on SO(3) x S^2": lambda: refine_lm_essential(CEs, R0, t0),
              "dual certificate": lambda: certify_local(CEs, R, t, target=-STRICT_MARGIN),
              "cheirality counts x2": lambda: (cheirality_counts(p.f1, p.f2, R, t),
                                               cheirality_counts(p.f1, p.f2, R.T, t)),
              "parallax test": lambda: parallax_test(p, R, t),
              "planar test": lambda: planar_test(p, s_epi),
              "whole solve_relative_pose(fast)": lambda: solve_relative_pose(inst.f1, inst.f2, method="fast")}
    return {name: _times(fn, reps) for name, fn in stages.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--instances", type=int, default=30)
    ap.add_argument("--reps", type=int, default=20)
    args = ap.parse_args()
    single_threaded_blas()
    stages: dict[str, list] = {}
    for s in range(args.instances):
        for name, ts in _stage_times(make_instance(seed=s, num_points=args.n), args.reps).items():
            stages.setdefault(name, []).extend(ts)
    med = {k: 1e6 * float(np.median(v)) for k, v in stages.items()}
    whole = med.pop("whole solve_relative_pose(fast)")
    print(f"N = {args.n}, {args.instances} instances x {args.reps} repetitions, median [us]\n")
    print("| stage | median [us] |\n|---|---|")
    for k, v in med.items():
        print(f"| {k} | {v:.1f} |")
    print(f"| sum of the stages | {sum(med.values()):.1f} |")
    print(f"| whole solve_relative_pose(method='fast') | {whole:.1f} |")
    print(f"| rest: Python glue (result, relabelling, dataclasses, dispatch) | {whole - sum(med.values()):.1f} |")


if __name__ == "__main__":
    main()
