"""Where the time of one `robust="ransac"` solve goes: each pipeline stage timed inside real solves.

    .venv/bin/python experiments/robust_breakdown.py [--instances 40] [--reps 3]

Two settings: N = 100 outlier-free (the node benchmark's input) and N = 500 with 30% outliers
(sigma 1 px at f = 800 px, FOV 60 deg, baseline 0.5 m; the robust comparison with PoseLib). The
stage functions are wrapped with timers (a stage's time includes the stages it calls, so rows
overlap: indented rows are inside the row above); the first table row is the plain solve without
wrappers. Also printed: Python function calls per solve (cProfile) and the 5-point solver's CPU
time per sample. Medians per solve in microseconds.
"""
from __future__ import annotations

import argparse
import cProfile
import importlib
import pstats
import time
from collections import defaultdict

import numpy as np

from relpose_ros import single_threaded_blas
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance

STAGES = [  # (module, function, depth in the call tree)
    ("relpose_ros.robust.ransac", "ransac_essential", 1),
    ("relpose_ros.robust.ransac", "five_point_batch", 2),
    ("relpose_ros.robust.ransac", "msac_scores", 2),
    ("relpose_ros.robust.ransac", "_local_opt", 2),
    ("relpose_ros.robust.ransac", "rotation_alternative", 1),
    ("relpose_ros.robust.ransac", "_reconsensus", 1),
    ("relpose_ros.robust.ransac", "check_support", 1),
    ("relpose_ros.core", "_refine", 1),
    ("relpose_ros.core", "refine_certified", 2),
    ("relpose_ros.core", "sampson_covariances", 2),
    ("relpose_ros.core", "direction_sigma_deg", 2),
    ("relpose_ros.core", "_support", 1),
]
SETTINGS = {"N 100, outlier-free": dict(num_points=100),
            "N 500, 30% outliers": dict(num_points=500, sigma_px=1.0, fov_deg=60.0, translation=0.5, min_depth=1.0,
                                        max_depth=4.0, outlier_ratio=0.3, focal_px=800.0)}


def _wrap(acc: dict) -> list:
    """Install timing wrappers on STAGES; returns what to restore."""
    saved = []
    for mod_name, name, _ in STAGES:
        mod = importlib.import_module(mod_name)
        fn = getattr(mod, name)
        saved.append((mod, name, fn))

        def timed(*a, _fn=fn, _key=name, **k):
            t0 = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                acc[_key][-1] += time.perf_counter() - t0
        setattr(mod, name, timed)
    return saved


def _solve(inst, focal):
    return solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=focal)


def breakdown(insts, focal, reps: int) -> None:
    for inst in insts[:3]:
        _solve(inst, focal)  # warm-up
    plain = []
    for _ in range(reps):
        for inst in insts:
            t0 = time.perf_counter()
            _solve(inst, focal)
            plain.append(time.perf_counter() - t0)
    acc = defaultdict(list)
    saved = _wrap(acc)
    try:
        for _ in range(reps):
            for inst in insts:
                for _m, name, _d in STAGES:
                    acc[name].append(0.0)
                _solve(inst, focal)
    finally:
        for mod, name, fn in saved:
            setattr(mod, name, fn)
    prof = cProfile.Profile()
    prof.enable()
    for inst in insts:
        _solve(inst, focal)
    prof.disable()
    calls = pstats.Stats(prof).total_calls / len(insts)
    print("| stage | median us per solve |\n|---|---|")
    print(f"| whole solve (no wrappers) | {1e6 * np.median(plain):.0f} |")
    for _m, name, depth in STAGES:
        print(f"| {'&nbsp;&nbsp;' * (depth - 1)}{name} | {1e6 * np.median(acc[name]):.0f} |")
    print(f"\nPython function calls per solve: {calls:.0f}")


def five_point_cpu(reps: int = 20) -> float:
    """CPU microseconds per 5-point sample (thread time, min over reps of 500 samples)."""
    from relpose_ros.robust.consensus import draw_samples
    from relpose_ros.robust.five_point import five_point_batch
    inst = make_instance(0, num_points=100, sigma_px=0.5)
    idx = draw_samples(np.random.default_rng(0), 100, 500, 5)
    a, b = inst.f1[idx], inst.f2[idx]
    five_point_batch(a, b)
    ts = []
    for _ in range(reps):
        t0 = time.thread_time()
        five_point_batch(a, b)
        ts.append(time.thread_time() - t0)
    return 1e6 * min(ts) / 500


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    single_threaded_blas()
    for label, kw in SETTINGS.items():
        focal = kw.get("focal_px")
        insts = [make_instance(s, **kw) for s in range(args.instances)]
        print(f"\n## {label}\n")
        breakdown(insts, focal, args.reps)
    print(f"\n5-point solver: {five_point_cpu():.1f} us CPU per sample")


if __name__ == "__main__":
    main()
