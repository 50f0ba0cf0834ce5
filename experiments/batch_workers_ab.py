"""`relpose_batch bench` (1 and 2 local workers) in a base commit and in this checkout, alternating.

    .venv/bin/python experiments/batch_workers_ab.py --base COMMIT --pairs 2000 --rounds 3

Each round runs the bench once per tree (base first, then this checkout, in a child process with
PYTHONPATH at its tree; see trees.py; one unreported small run per tree first fills its numba cache)
and prints its pairs/s at 1 and 2 workers, the speedup and
the workers' CPU time per pair; medians over the rounds at the end.
"""
from __future__ import annotations

import argparse
import statistics
import sys

from trees import base_and_this, run_in_tree

CHILD = """
import json, os, sys, tempfile
import relpose_ros
from relpose_ros.cli.batch import main
with tempfile.TemporaryDirectory() as d:
    path = os.path.join(d, "bench.json")
    main(["bench", "--pairs", sys.argv[1], "--workers-list", "1", "2", "--repeats", "1", "--no-progress",
          "--json", path])
    fig = json.load(open(path))
loc = fig["local"]
print(json.dumps({"file": relpose_ros.__file__, "speedup": fig["speedup_2_vs_1"],
                  "pps1": loc["1"]["pairs_per_s"], "pps2": loc["2"]["pairs_per_s"],
                  "cpu1": loc["1"]["mean_cpu_per_pair_s"], "cpu2": loc["2"]["mean_cpu_per_pair_s"],
                  "load": os.getloadavg()[0]}))
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="base commit")
    p.add_argument("--pairs", type=int, default=2000)
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args(argv)
    with base_and_this(a.base) as trees:
        res = {label: [] for label in trees}
        for tree in trees.values():  # unreported: fills a fresh tree's numba cache (compilation)
            run_in_tree(tree, CHILD, 64)
        for r in range(a.rounds):
            for label, tree in trees.items():
                out = run_in_tree(tree, CHILD, a.pairs)
                res[label].append(out)
                print(f"round {r + 1}, {label}: {out['pps1']:.1f} -> {out['pps2']:.1f} pairs/s = "
                      f"{out['speedup']:.2f}x; CPU per pair {1e3 * out['cpu1']:.2f} -> {1e3 * out['cpu2']:.2f} ms "
                      f"(load average {out['load']:.1f} after)", flush=True)
    for label, outs in res.items():
        med = {k: statistics.median(o[k] for o in outs) for k in ("speedup", "pps1", "pps2", "cpu1", "cpu2")}
        rounds = ", ".join(f"{o['speedup']:.2f}x" for o in outs)
        print(f"{label}: median speedup {med['speedup']:.2f}x (per round {rounds}); "
              f"pairs/s {med['pps1']:.1f} -> {med['pps2']:.1f}; "
              f"CPU per pair {1e3 * med['cpu1']:.2f} -> {1e3 * med['cpu2']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
