"""First-call latency of the compiled path: a fresh process with an empty numba cache (compiles
every kernel), then fresh processes that load the cached machine code, as a node start does after
the first run. Each process times: import of relpose_ros.core, the first `fast` solve (N = 100),
and the median of 200 more; with --robust the first robust solve instead (robust="ransac",
focal_px 800, N = 500 with 30% outliers) and the median of 20 more.

    .venv/bin/python experiments/compiled_first_call.py [--warm-runs 3] [--robust]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time
robust = sys.argv[1] == "robust"
t0 = time.perf_counter()
from relpose_ros import single_threaded_blas
single_threaded_blas()
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
t1 = time.perf_counter()
if robust:
    insts = [make_instance(seed=s, num_points=500, sigma_px=1.0, fov_deg=60.0, translation=0.5, min_depth=1.0,
                           max_depth=4.0, outlier_ratio=0.3) for s in range(21)]
    kw = {"robust": "ransac", "focal_px": 800.0}
else:
    insts = [make_instance(seed=s, num_points=100) for s in range(201)]
    kw = {"method": "fast"}
t2 = time.perf_counter()
solve_relative_pose(insts[0].f1, insts[0].f2, **kw)
t3 = time.perf_counter()
ts = []
for i in insts[1:]:
    a = time.perf_counter()
    solve_relative_pose(i.f1, i.f2, **kw)
    ts.append(time.perf_counter() - a)
ts.sort()
print(json.dumps({"import_s": t1 - t0, "first_s": t3 - t2, "median_ms": 1e3 * ts[len(ts) // 2]}))
"""


def run(cache_dir: str, workload: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", CHILD, workload], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--warm-runs", type=int, default=3)
    ap.add_argument("--robust", action="store_true", help="time robust='ransac' solves (N 500, 30%% outliers)")
    args = ap.parse_args()
    workload = "robust" if args.robust else "fast"
    with tempfile.TemporaryDirectory() as cache:
        rows = [("empty cache (compiles)", run(cache, workload))]
        rows += [(f"cached, run {k + 1}", run(cache, workload)) for k in range(args.warm_runs)]
    print(f"| process | import relpose_ros.core [s] | first {workload} solve [s] | then median [ms] |")
    print("|---|---|---|---|")
    for label, r in rows:
        print(f"| {label} | {r['import_s']:.2f} | {r['first_s']:.3f} | {r['median_ms']:.3f} |")


if __name__ == "__main__":
    main()
