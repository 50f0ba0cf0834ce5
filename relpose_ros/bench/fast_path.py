"""Benchmark of the fast certifiable path, side by side on seeded instances.

    relpose_bench fast [--instances 200] [--sdp-instances 20] [--soundness 1000]
                       [--plot docs/bench_fast_timing.png]

Prints: median time of `fast` at N = 10, 100, 1000, 10000 (data matrix included) against `sdp` and
the nonmin-pose models (when installed) on the same instances; fractions certified by `fast` alone
and by `auto` on the seed's default setting and on sigma = 2 px, N = 8, FOV 60 deg; and the
soundness check: every `fast` certificate's cost equals the SDP's certified optimum.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from relpose_ros.bench.methods import build, nonmin_available
from relpose_ros.bench.plots import timing_figure
from relpose_ros.bench.sweeps import DEFAULTS
from relpose_ros.certificate.bound import is_certified
from relpose_ros.core import solve_relative_pose
from relpose_ros.certificate.shor40.lifting import data_matrix
from relpose_ros.certificate.shor40.pipeline import solve_seed_sdp
from relpose_ros.data.synthetic import make_instance
from relpose_ros.problem import validate_bearings
from relpose_ros.progress import progress

SETTINGS = {"seed default (0.5 px, N=10, FOV 100)": {},
            "hard (2 px, N=8, FOV 60)": {"sigma_px": 2.0, "num_points": 8, "fov_deg": 60.0}}


def timed(fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


def timing(args) -> list[dict]:
    peers = build(["C2P", "C2PFast", "EssentialZhao", "EssentialGSalguero"]) if nonmin_available() else []
    if not peers:
        print("note: nonmin-pose not installed (pip install -r requirements-bench.txt); peers skipped")
    print("\n## Median wall time per solve [ms] (same seeded instances per row)")
    print("(fast = the default call, with the Sampson refinement; fast0 = the same with refine=None: the\n"
          "certified solve alone, comparable with the peers, which do not refine)\n")
    print("| N | fast | fast0 | sdp | " + " | ".join(p.name for p in peers)
          + " | sdp/fast | best peer/fast | sdp/fast0 | best peer/fast0 |")
    print("|---|---|---|---|" + "---|" * len(peers) + "---|---|---|---|")
    rows = []
    for n in (10, 100, 1000, 10000):
        insts = [make_instance(seed=s, num_points=n) for s in range(args.timing_instances)]
        solve_relative_pose(insts[0].f1, insts[0].f2, method="fast")  # warm caches
        tf = [timed(solve_relative_pose, i.f1, i.f2, method="fast")[1] for i in insts]
        t0 = [timed(solve_relative_pose, i.f1, i.f2, method="fast", refine=None)[1] for i in insts]
        ts = ([timed(solve_relative_pose, i.f1, i.f2, method="sdp")[1] for i in insts[:args.sdp_instances]]
              if n <= 1000 else [])
        tp = {p.name: [p.run(i.f1, i.f2).time_s for i in insts] for p in peers}
        mf, m0 = np.median(tf), np.median(t0)
        ms = np.median(ts) if ts else float("nan")
        best = min((np.median(v) for v in tp.values()), default=float("nan"))
        cells = " | ".join(f"{1e3 * np.median(v):.2f}" for v in tp.values())
        print(f"| {n} | {1e3 * mf:.3f} | {1e3 * m0:.3f} | {1e3 * ms:.0f} | {cells} | {ms / mf:.0f}x | {best / mf:.2f}x"
              f" | {ms / m0:.0f}x | {best / m0:.2f}x |")
        for name, ts_m in [("fast", tf), ("fast0", t0), ("sdp", ts), *tp.items()]:
            rows += [dict(DEFAULTS, num_points=n, method=name, time_ms=1e3 * t) for t in ts_m]
    return rows


def fractions(args) -> None:
    print("\n## Certified fraction")
    for label, cfg in SETTINGS.items():
        n_fast = n_auto = n_sdp = n_both = n_fast_sdp = 0
        for s in progress(range(args.instances), label=label, enabled=args.progress):
            inst = make_instance(seed=s, **cfg)
            f = solve_relative_pose(inst.f1, inst.f2, method="fast").certified
            n_fast += f
            if s < args.sdp_instances:
                a = solve_relative_pose(inst.f1, inst.f2, method="auto").certified
                d = solve_relative_pose(inst.f1, inst.f2, method="sdp").certified
                n_auto += a
                n_sdp += d
                n_both += a and d
                n_fast_sdp += f and d
        k = min(args.sdp_instances, args.instances)
        print(f"- {label}: fast alone {n_fast}/{args.instances} ({100 * n_fast / args.instances:.1f}%); "
              f"on the first {k}: auto {n_auto}/{k}, sdp {n_sdp}/{k}, auto certified where sdp is: "
              f"{n_both}/{n_sdp}, fast alone certified where sdp is: {n_fast_sdp}/{n_sdp} "
              f"({100 * n_fast_sdp / max(n_sdp, 1):.1f}%)")
    print("  (statuses pure_rotation/ambiguous count as not certified: see relpose_ros/degeneracy/)")


def soundness(args) -> None:
    """Whenever fast certifies, its cost must equal the SDP's certified optimum (within tolerance)."""
    checked = false_cert = 0
    for s in progress(range(args.soundness), label="soundness", enabled=args.progress):
        cfg = list(SETTINGS.values())[s % 2]
        inst = make_instance(seed=10_000 + s, **cfg)
        res = solve_relative_pose(inst.f1, inst.f2, method="fast")
        if res.certificate is not None and res.gap is not None and is_certified(res.cost, res.lower_bound, 1e-9, 1e-6):
            p = validate_bearings(inst.f1, inst.f2)
            ref = solve_seed_sdp(data_matrix(p), p.essential_data)
            if is_certified(ref.cost, ref.lower_bound, 1e-9, 1e-6):
                checked += 1
                false_cert += res.cost > ref.cost + max(1e-9, 1e-6 * ref.cost)
    print(f"\n## Soundness: {args.soundness} instances, {checked} fast certificates compared with a "
          f"certified SDP optimum: {false_cert} false certificates")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench fast", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--sdp-instances", type=int, default=20)
    ap.add_argument("--timing-instances", type=int, default=30)
    ap.add_argument("--soundness", type=int, default=200)
    ap.add_argument("--plot", help="PNG of the timing table (time per solve vs N, log-log)")
    ap.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    args = ap.parse_args(argv)
    rows = timing(args) if args.timing_instances > 0 else []
    if args.plot and rows:
        methods = list(dict.fromkeys(r["method"] for r in rows))
        print(f"\nplot: {timing_figure(rows, methods, args.plot, dpi=96)}")
    if args.instances > 0:
        fractions(args)
    if args.soundness > 0:
        soundness(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
