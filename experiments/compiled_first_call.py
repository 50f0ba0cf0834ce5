"""First-call latency of the compiled path: a fresh process with an empty numba cache (compiles
every kernel), then fresh processes that load the cached machine code, as a node start does after
the first run. Each process times: import of relpose_ros.core, the first `fast` solve (N = 100),
and the median of 200 more.

    .venv/bin/python experiments/compiled_first_call.py [--warm-runs 3]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, time
t0 = time.perf_counter()
from relpose_ros import single_threaded_blas
single_threaded_blas()
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
t1 = time.perf_counter()
insts = [make_instance(seed=s, num_points=100) for s in range(201)]
t2 = time.perf_counter()
solve_relative_pose(insts[0].f1, insts[0].f2, method="fast")
t3 = time.perf_counter()
ts = []
for i in insts[1:]:
    a = time.perf_counter()
    solve_relative_pose(i.f1, i.f2, method="fast")
    ts.append(time.perf_counter() - a)
ts.sort()
print(json.dumps({"import_s": t1 - t0, "first_s": t3 - t2, "median_ms": 1e3 * ts[len(ts) // 2]}))
"""


def run(cache_dir: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--warm-runs", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        rows = [("empty cache (compiles)", run(cache))]
        rows += [(f"cached, run {k + 1}", run(cache)) for k in range(args.warm_runs)]
    print("| process | import relpose_ros.core [s] | first fast solve [s] | then median [ms] |")
    print("|---|---|---|---|")
    for label, r in rows:
        print(f"| {label} | {r['import_s']:.2f} | {r['first_s']:.3f} | {r['median_ms']:.3f} |")


if __name__ == "__main__":
    main()
