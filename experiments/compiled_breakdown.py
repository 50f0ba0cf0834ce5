"""Where a `fast` solve's time goes: the stages of the one fused kernel (compiled/fast_solve.py),
each timed alone on the same instances, against the whole kernel call, its Python wrapper
(certificate.essential16.pipeline.solve_fast_fused) and solve_relative_pose(method="fast") in the
same run; the rest is Python (validation of shapes, certificate and result objects, labels).

    .venv/bin/python experiments/compiled_breakdown.py [--n 100] [--instances 20] [--reps 20]
        [--base COMMIT]

--base: also the whole solve_relative_pose(method="fast") (refine=None and the default refinement)
of COMMIT and of this checkout side by side, each tree in its own child process, alternating in
rounds (experiments/trees.py), and COMMIT's own copy of this script (its stage table), if it has one.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

CHILD = r'''
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import relpose_ros
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
n, a, b, reps = (int(v) for v in sys.argv[1:5])
insts = [make_instance(seed=s, num_points=n) for s in range(a, b)]
out = {"file": relpose_ros.__file__}
for label, refine in (("refine=None", None), ("default (sampson refinement)", "sampson")):
    solve_relative_pose(insts[0].f1, insts[0].f2, method="fast", refine=refine)
    ts = []
    for _ in range(reps):
        for i in insts:
            t0 = time.perf_counter()
            solve_relative_pose(i.f1, i.f2, method="fast", refine=refine)
            ts.append(time.perf_counter() - t0)
    out[label] = ts
print(json.dumps(out))
'''


def _times(fn, reps: int) -> list[float]:
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return ts


def _stage_times(inst, reps: int) -> dict[str, list]:
    from relpose_ros.certificate.essential16.dual import kernel_constants
    from relpose_ros.certificate.essential16.pipeline import STRICT_MARGIN, _fused_constants, solve_fast_fused
    from relpose_ros.compiled import fast_solve as fsk
    from relpose_ros.compiled.data import essential_data_matrix
    from relpose_ros.compiled.degeneracy import homography_dlt, kabsch, m_eig_ratio
    from relpose_ros.compiled.dense import trace_scale
    from relpose_ros.compiled.dual import certify
    from relpose_ros.compiled.geometry import linear_start_and_spectrum
    from relpose_ros.compiled.lm import refine_lm
    from relpose_ros.core import solve_relative_pose
    from relpose_ros.geometry.canonical import E0, J0, T2
    from relpose_ros.geometry.essential import W

    n = inst.f1.shape[0]
    f1, f2, w = np.ascontiguousarray(inst.f1), np.ascontiguousarray(inst.f2), np.ones(n)
    K = kernel_constants()
    sc = np.zeros(fsk.N_SCALARS)
    u1, u2, C, Cr = fsk._pass_data(f1, f2, w, 1e-100, 1e100, sc)
    CEs = C * trace_scale(C)
    R0, t0, spectrum = linear_start_and_spectrum(C, W)
    lam2 = spectrum[1] * trace_scale(C)
    R, t, _ = refine_lm(CEs, R0, t0, E0, J0, T2, 50, 1e-13)
    Ro, H = kabsch(Cr), homography_dlt(C)
    args = (f1, f2, w, 5, *_fused_constants())
    stages = {
        "pass 1: unit rows, weight checks, C_E, Kabsch cross-covariance": lambda: fsk._pass_data(
            f1, f2, w, 1e-100, 1e100, sc),
        "  of which C_E (its 36 distinct moments)": lambda: essential_data_matrix(u1, u2, w),
        "linear start (9x9 eigh, 3x3 SVD)": lambda: linear_start_and_spectrum(C, W),
        "LM on SO(3) x S^2": lambda: refine_lm(CEs, R0, t0, E0, J0, T2, 50, 1e-13),
        "dual certificate": lambda: certify(CEs, R, t, -STRICT_MARGIN, 60, lam2, *K),
        "O(1) statistics: Kabsch SVD, homography DLT (9x9 eigh), M(R) eigenvalues": lambda: (
            kabsch(Cr), homography_dlt(C), m_eig_ratio(C, R)),
        "pass 2: cheirality x2, epipolar, Sampson, rotation-only and homography costs":
            lambda: fsk._pass_statistics(u1, u2, w, R, t, Ro, H, True, sc),
        "=whole fused kernel call": lambda: fsk.fast_solve(*args),
        "=solve_fast_fused (kernel + wrapper: shapes, certificate objects)": lambda: solve_fast_fused(
            inst.f1, inst.f2, None, 5, 1e-9, 1e-6),
        "=solve_relative_pose(method='fast', refine=None)": lambda: solve_relative_pose(
            inst.f1, inst.f2, method="fast", refine=None),
    }
    return {name: _times(fn, reps) for name, fn in stages.items()}


def _breakdown(args) -> None:
    from relpose_ros import single_threaded_blas
    from relpose_ros.data.synthetic import make_instance

    single_threaded_blas()
    stages: dict[str, list] = {}
    for s in range(args.instances):
        for name, ts in _stage_times(make_instance(seed=s, num_points=args.n), args.reps).items():
            stages.setdefault(name, []).extend(ts)
    med = {k: 1e6 * float(np.median(v)) for k, v in stages.items()}
    parts = {k: v for k, v in med.items() if not k.startswith(("=", " "))}
    kernel = med["=whole fused kernel call"]
    wrapper = med["=solve_fast_fused (kernel + wrapper: shapes, certificate objects)"]
    whole = med["=solve_relative_pose(method='fast', refine=None)"]
    print(f"N = {args.n}, {args.instances} instances x {args.reps} repetitions, median [us]\n")
    print("| stage | median [us] |\n|---|---|")
    for k, v in med.items():
        if not k.startswith("="):
            print(f"| {k} | {v:.1f} |")
    print(f"| sum of the stages | {sum(parts.values()):.1f} |")
    print(f"| whole fused kernel call | {kernel:.1f} |")
    print(f"| rest of the kernel (its own calls, allocations, argument and result boxing) | "
          f"{kernel - sum(parts.values()):.1f} |")
    print(f"| Python wrapper solve_fast_fused (shape checks, bound, Certificate) | {wrapper - kernel:.1f} |")
    print(f"| core: result, degeneracy verdict (F quantiles), RelPoseResult | {whole - wrapper:.1f} |")
    print(f"| whole solve_relative_pose(method='fast', refine=None) | {whole:.1f} |")


def _side_by_side(args) -> None:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from trees import base_and_this, run_in_tree

    with base_and_this(args.base) as trees:
        base_script = os.path.join(trees[f"base {args.base}"], "experiments", "compiled_breakdown.py")
        times: dict = {}
        rounds = 4
        step = max(1, args.instances // rounds)
        for r in range(rounds):
            for k, tree in (trees.items() if r % 2 == 0 else reversed(list(trees.items()))):
                out = run_in_tree(tree, CHILD, args.n, r * step, (r + 1) * step, args.reps)
                for label in ("refine=None", "default (sampson refinement)"):
                    times.setdefault((k, label), []).extend(out[label])
        print(f"\nwhole solve_relative_pose(method='fast'), N = {args.n}, median [us] ({rounds} alternating rounds)\n")
        print("| tree | refine=None | default (sampson refinement) |\n|---|---|---|")
        for k in trees:
            print(f"| {k} | {1e6 * np.median(times[(k, 'refine=None')]):.1f} | "
                  f"{1e6 * np.median(times[(k, 'default (sampson refinement)')]):.1f} |")
        if os.path.exists(base_script):
            print(f"\nbase {args.base}'s own stage table (its experiments/compiled_breakdown.py):\n", flush=True)
            env = {**os.environ, "PYTHONPATH": trees[f"base {args.base}"]}
            subprocess.run([sys.executable, base_script, "--n", str(args.n), "--instances", str(args.instances),
                            "--reps", str(args.reps)], env=env, cwd=trees[f"base {args.base}"], check=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--instances", type=int, default=20)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--base", help="also time this commit's solve_relative_pose side by side")
    args = ap.parse_args()
    _breakdown(args)
    if args.base:
        _side_by_side(args)


if __name__ == "__main__":
    main()
