#!/usr/bin/env python3
"""robust="ransac" speed, before vs after, measured side by side in one run on the same instances.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_ransac_speed.py
    .venv/bin/python scripts/bench_ransac_speed.py --before 9af8d55 --instances 40 --sizes 100 500

"before" is relpose_ros/robust.py at a git revision (default 9af8d55: OpenCV's 5-point called once
per sample), loaded as a module next to the current one; both run the same user solve
(solve_relative_pose(..., method, robust=None)) on the same seeded instances, alternating per
instance so machine load hits both alike. Prints per (N, outlier ratio): median / p90 time of
each, the ratio, median rotation error of each, and median RANSAC samples drawn.
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
import warnings
from functools import partial
from pathlib import Path

import numpy as np

from relpose_ros.robust import ransac as after
from relpose_ros.core import solve_relative_pose
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.problem import validate_bearings
from relpose_ros.data.synthetic import make_instance

ROOT = Path(__file__).resolve().parents[1]


def load_before(rev: str):
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:relpose_ros/robust.py"],
                         check=True, capture_output=True, text=True).stdout
    name = "relpose_ros._robust_before"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "relpose_ros"
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:relpose_ros/robust.py", "exec"), mod.__dict__)
    return mod


def run_one(mod, inst, method):
    problem = validate_bearings(inst.f1, inst.f2, None)
    solve = partial(solve_relative_pose, method=method, robust=None)
    t0 = time.perf_counter()
    res = mod.run(problem, "ransac", solve, None, mod.RobustOptions())
    return time.perf_counter() - t0, res


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="9af8d55", help="git revision of the baseline robust.py")
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100])
    ap.add_argument("--ratios", type=float, nargs="+", default=[0.0, 0.3])
    ap.add_argument("--method", default="auto")
    a = ap.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    before = load_before(a.before)
    print(f"# bench_ransac_speed: method {a.method}, robust ransac, before = {a.before}, after = working tree; "
          f"{a.instances} instances per row, alternating")
    for n in a.sizes:
        for ratio in a.ratios:
            tb, ta, eb, ea, ib, ia, sb, sa = [], [], [], [], [], [], [], []
            for s in range(a.instances):
                inst = make_instance(60_000 + s, n, sigma_px=0.5, outlier_ratio=ratio)
                if s == 0:  # warm-up (imports, caches) outside the figures
                    run_one(before, inst, a.method), run_one(after, inst, a.method)
                for mod, t, e, it, st in ((before, tb, eb, ib, sb), (after, ta, ea, ia, sa))[::1 if s % 2 else -1]:
                    dt, res = run_one(mod, inst, a.method)
                    t.append(dt)
                    e.append(rotation_angle_deg(res.R, inst.R))
                    it.append(res.info.get("ransac_iterations", 0))
                    st.append(res.certified)
            mb, ma = np.median(tb), np.median(ta)
            print(f"[N {n}, {int(ratio * 100)}% outliers] before median {mb * 1e3:.2f} ms (p90 "
                  f"{np.percentile(tb, 90) * 1e3:.2f}), after median {ma * 1e3:.2f} ms (p90 "
                  f"{np.percentile(ta, 90) * 1e3:.2f}); speed-up {mb / ma:.2f}x | rot err median before "
                  f"{np.median(eb):.4f} deg, after {np.median(ea):.4f} deg (max {np.max(eb):.3f} / {np.max(ea):.3f}); "
                  f"certified {np.mean(sb) * 100:.0f}% / {np.mean(sa) * 100:.0f}%; samples median "
                  f"{np.median(ib):.0f} / {np.median(ia):.0f}")


if __name__ == "__main__":
    main()
