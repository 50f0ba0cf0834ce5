"""What the homography mismatch pass costs the fast path: docs/robust.md, "A threshold at the noise level".

    .venv/bin/python experiments/plane_pass_cost.py --instances 30 --rounds 8

Median time of solve_relative_pose(f1, f2, method="fast", refine=None) on seeded generic instances
(N 100), alternating rounds with degeneracy.planar._without_transfer_outliers as is and replaced by a
no-op (the plane test's verdict is the same on these: none is planar).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import relpose_ros.degeneracy.planar as planar
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance


def median_us(insts) -> float:
    times = []
    for i in insts:
        t0 = time.perf_counter()
        solve_relative_pose(i.f1, i.f2, method="fast", refine=None)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e6


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--instances", type=int, default=30)
    p.add_argument("--rounds", type=int, default=8)
    a = p.parse_args(argv)
    insts = [make_instance(s, 100) for s in range(a.instances)]
    median_us(insts)  # load the kernels
    as_is, off = planar._without_transfer_outliers, (lambda *args, **kw: None)
    with_pass, without = [], []
    for _ in range(a.rounds):
        planar._without_transfer_outliers = as_is
        with_pass.append(median_us(insts))
        planar._without_transfer_outliers = off
        without.append(median_us(insts))
    planar._without_transfer_outliers = as_is
    print(f"with the pass: {np.round(with_pass, 1)} us, median {np.median(with_pass):.1f}")
    print(f"without:       {np.round(without, 1)} us, median {np.median(without):.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
