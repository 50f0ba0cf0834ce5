"""What a new local-engine pool costs before its first result, in a base commit and in this checkout.

    .venv/bin/python experiments/batch_worker_start.py --base COMMIT --runs 3

In a fresh driver process per run (child with PYTHONPATH at the tree, see trees.py): a first pool
(which starts the forkserver) and then a second one (forkserver already running), each solving one
chunk of 4 synthetic pairs (N 100, 20% outliers, node defaults) on 1 worker. Printed: the wall time
from pool creation to the chunk's rows, and the worker CPU time of the chunk's first and second
pair (the first pair of a worker pays for loading the compiled kernels unless the forkserver did).
Runs alternate base / this checkout; medians at the end.
"""
from __future__ import annotations

import argparse
import statistics
import sys

from trees import base_and_this, run_in_tree

CHILD = """
import json, time
import relpose_ros
from relpose_ros.batch.config import load_params
from relpose_ros.batch.engines import LocalEngine
from relpose_ros.batch.synthetic_db import bearing_tasks, instances

if __name__ == "__main__":
    params = load_params(None)
    tasks = bearing_tasks(instances(4, num_points=100, outlier_ratio=0.2))
    out = {"file": relpose_ros.__file__}
    for name in ("first_pool", "second_pool"):
        t0 = time.perf_counter()
        (_, rows), = list(LocalEngine(1).run([(0, tasks)], params))
        out[name] = {"wall_s": time.perf_counter() - t0, "cpu_pair1_s": rows[0]["task_cpu_s"],
                     "cpu_pair2_s": rows[1]["task_cpu_s"]}
    print(json.dumps(out))
"""

POOLS, KEYS = ("first_pool", "second_pool"), ("wall_s", "cpu_pair1_s", "cpu_pair2_s")


def _line(d: dict) -> str:
    return "; ".join(f"{pool.replace('_', ' ')}: {d[pool]['wall_s']:.2f} s to the rows, pair 1 / 2 CPU "
                     f"{1e3 * d[pool]['cpu_pair1_s']:.1f} / {1e3 * d[pool]['cpu_pair2_s']:.1f} ms"
                     for pool in POOLS)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="base commit")
    p.add_argument("--runs", type=int, default=3)
    a = p.parse_args(argv)
    with base_and_this(a.base) as trees:
        res = {label: [] for label in trees}
        for tree in trees.values():  # unreported: fills a fresh tree's numba cache (compilation)
            run_in_tree(tree, CHILD)
        for r in range(a.runs):
            for label, tree in trees.items():
                res[label].append(run_in_tree(tree, CHILD))
                print(f"run {r + 1}, {label}: {_line(res[label][-1])}", flush=True)
    for label, outs in res.items():
        med = {pool: {k: statistics.median(o[pool][k] for o in outs) for k in KEYS} for pool in POOLS}
        print(f"{label} (medians of {a.runs}): {_line(med)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
