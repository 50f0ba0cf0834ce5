"""Wall time of the seed's SDP path (method "sdp") per stage, against a naive per-call cvxpy build.

    relpose_bench sdp --instances 20

For N in --sizes (default 10 100 1000) and K seeded instances of the seed's default configuration
(sigma 0.5 px, FOV 100 deg, |t| <= 2 m; make_instance(seed=k, num_points=N)), it times
  build     validate_bearings + data matrices C (27x27) and C_E (9x9), O(N), + scaled Q0 (40x40)
  solve     sdp.solve_relaxation: Clarabel on the dual SDP (constraint operator cached, only b changes)
  rec+cert  8pt extra starts, candidates_from_moment, best candidate, LM refinement, polished
            certificate (the rest of shor40.pipeline.solve_seed_sdp's first attempt, same calls in the
            same order; solve_seed_sdp retries with other objective scalings only when the bound does
            not certify: the api column includes those retries, the summary counts them)
  api       solve_relative_pose(f1, f2, method="sdp") end to end (adds degeneracy labelling etc.)
and the same relaxation built naively per call with cvxpy (Variable Z 40x40 PSD, trace(A_k Z) == 0
for the 505 independent A_k, Z[0,0] == 1, minimize trace(s Q0 Z), same s = 1/trace(C) and the same
Clarabel tolerances), split into cvxpy compile time and Clarabel time, in the same run on the same
instances. It also compares the naive dual value (minus the dual of Z[0,0] == 1: cvxpy's Lagrangian
adds y (Z00 - 1) with the sign that makes the bound -y) with ours (sol.rho), both in scaled units.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from relpose_ros.certificate.shor40.constraints import independent_constraints
from relpose_ros.certificate.shor40.lifting import data_matrix, objective_matrix
from relpose_ros.certificate.shor40.pipeline import best_candidate, certify_multipliers
from relpose_ros.certificate.shor40.recovery import candidates_from_moment
from relpose_ros.certificate.shor40.sdp import _settings, solve_relaxation
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import symmetric_candidates
from relpose_ros.linalg import trace_scale
from relpose_ros.local.linear import eight_point
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import validate_bearings

OWN_THREAD_LIMITS = True  # relpose_bench does not wrap this command in threadpool_limits(1): --blas-threads
SDP_TOL = 1e-11  # shor40.pipeline.solve_seed_sdp's default


def ours(f1, f2):
    """The staged pipeline; returns (times dict, SdpSolution, Certified, scale s, scaled Q0)."""
    t0 = time.perf_counter()
    problem = validate_bearings(f1, f2)
    C = data_matrix(problem)
    CE = problem.essential_data
    s = trace_scale(C)
    Q0s = objective_matrix(C) * s
    t1 = time.perf_counter()
    sol = solve_relaxation(Q0s, tol=SDP_TOL)
    t2 = time.perf_counter()
    extra = symmetric_candidates(*eight_point(problem))
    cands = candidates_from_moment(sol.Z) + list(extra)
    R, t = best_candidate(CE, cands)
    R, t, _ = refine_lm_essential(CE, R, t, grad_tol=1e-15)
    out = certify_multipliers(C, CE, R, t, [(sol.rho, sol.lam)])
    np.linalg.eigvalsh(sol.Z)  # solve_seed_sdp's moment-rank info
    t3 = time.perf_counter()
    times = {"build": t1 - t0, "solve": t2 - t1, "rec+cert": t3 - t2, "total": t3 - t0}
    return times, sol, out, s, Q0s


def naive_cvxpy(Q0s, cons):
    """Per-call cvxpy build of the same relaxation; returns (times dict, dual value, primal value)."""
    import cvxpy as cp

    st = _settings(SDP_TOL, 200)
    opts = {k: getattr(st, k) for k in ("max_iter", "tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio",
                                        "reduced_tol_gap_abs", "reduced_tol_gap_rel", "reduced_tol_feas")}
    t0 = time.perf_counter()
    Z = cp.Variable((40, 40), PSD=True)
    constraints = [cp.trace(A @ Z) == 0 for A in cons]
    homog = Z[0, 0] == 1
    constraints.append(homog)
    prob = cp.Problem(cp.Minimize(cp.trace(Q0s @ Z)), constraints)
    prob.solve(solver="CLARABEL", **opts)
    t1 = time.perf_counter()
    solver_t = float(prob.solver_stats.solve_time or np.nan)
    compile_t = float(getattr(prob, "compilation_time", None) or np.nan)
    return ({"total": t1 - t0, "compile": compile_t, "clarabel": solver_t},
            -float(homog.dual_value), float(prob.value), prob.status)  # -y: see module docstring


def med(xs):
    return statistics.median(xs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench sdp", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=20, help="K seeded instances per N (default 20)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    ap.add_argument("--no-naive", action="store_true", help="skip the cvxpy comparison")
    ap.add_argument("--seed0", type=int, default=0, help="first instance seed")
    ap.add_argument("--blas-threads", default="1",
                    help="BLAS/OpenMP threads (threadpoolctl; default 1: on a shared, oversubscribed machine "
                         "spinning BLAS workers slow the small lstsq and Clarabel); 'default' leaves them")
    args = ap.parse_args(argv)
    if args.blas_threads != "default" and not (args.blas_threads.isdigit() and int(args.blas_threads) > 0):
        raise ValueError(f"--blas-threads must be a positive integer or 'default', got {args.blas_threads!r}")
    with threadpool_limits(None if args.blas_threads == "default" else int(args.blas_threads)):
        return run(args)


def run(args) -> int:

    cons = independent_constraints()
    solve_relaxation(objective_matrix(np.eye(27)) / 27.0)  # warm caches (constraint operator)
    solve_relative_pose(*(lambda i: (i.f1, i.f2))(make_instance(seed=10**6)), method="sdp")
    if not args.no_naive:
        import cvxpy  # noqa: F401  (import time not charged to the first instance)

    print(f"# relpose_bench sdp: K={args.instances} instances per N, seeds {args.seed0}.."
          f"{args.seed0 + args.instances - 1}, sigma 0.5 px, FOV 100 deg, |t| <= 2 m")
    load = open("/proc/loadavg").read().split()[:3] if sys.platform == "linux" else "?"
    print(f"# python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} cpus, load average at start {load}, BLAS threads {args.blas_threads}")
    print("# times: median ms per solve")
    hdr = (f"{'N':>5} | {'build':>7} {'solve':>7} {'rec+cert':>8} {'ours':>7} | {'api':>7} | "
           f"{'naive':>7} {'compile':>7} {'clarabel':>8} | {'ratio':>6} | {'dual rel diff (max)':>19} | cert")
    print(hdr)
    print("-" * len(hdr))
    summary = []
    for n in args.sizes:
        T = {k: [] for k in ("build", "solve", "rec+cert", "total", "api", "naive", "compile", "clarabel")}
        rel_diffs, rel_vs_bound, abs_diffs, certified, statuses = [], [], [], 0, []
        iters, sdp_status, retries = [], [], 0
        for k in range(args.seed0, args.seed0 + args.instances):
            inst = make_instance(seed=k, num_points=n)
            times, sol, out, s, Q0s = ours(inst.f1, inst.f2)
            rho = sol.rho
            iters.append(sol.iterations)
            sdp_status.append(sol.status)
            for key, v in times.items():
                T[key].append(v)
            ta = time.perf_counter()
            res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
            T["api"].append(time.perf_counter() - ta)
            certified += bool(res.certified)
            retries += int(res.info.get("sdp_attempts", 1)) > 1
            if not args.no_naive:
                nt, rho_naive, _, status = naive_cvxpy(Q0s, cons)
                statuses.append(status)
                T["naive"].append(nt["total"])
                T["compile"].append(nt["compile"])
                T["clarabel"].append(nt["clarabel"])
                rel_diffs.append(abs(rho_naive - rho) / abs(rho))
                abs_diffs.append(abs(rho_naive - rho))  # scaled units: trace(s C) = 1
                lb_s = out.lower_bound * s  # our polished, verified bound in the same scaled units
                rel_vs_bound.append(abs(rho_naive - lb_s) / abs(lb_s))
        m = {k: 1e3 * med(v) if v else float("nan") for k, v in T.items()}
        ratio = m["naive"] / m["total"] if T["naive"] else float("nan")
        rd = max(rel_diffs) if rel_diffs else float("nan")
        print(f"{n:>5} | {m['build']:7.2f} {m['solve']:7.1f} {m['rec+cert']:8.2f} {m['total']:7.1f} | "
              f"{m['api']:7.1f} | {m['naive']:7.0f} {m['compile']:7.0f} {m['clarabel']:8.0f} | "
              f"{ratio:6.1f} | {rd:19.2e} | {certified}/{args.instances}")
        summary.append((n, m, rel_diffs, rel_vs_bound, abs_diffs, statuses, iters, sdp_status, retries))
    print()
    for n, m, rel_diffs, rel_vs_bound, abs_diffs, statuses, iters, sdp_status, retries in summary:
        share = {k: m[k] / m["total"] for k in ("build", "solve", "rec+cert")}
        dom = max(share, key=share.get)
        line = (f"N={n}: ours {m['total']:.1f} ms, dominated by {dom} ({100 * share[dom]:.0f}%; build "
                f"{100 * share['build']:.1f}%, solve {100 * share['solve']:.1f}%, rec+cert "
                f"{100 * share['rec+cert']:.1f}%); Clarabel iterations median {med(iters)} "
                f"({m['solve'] / med(iters):.0f} ms each), statuses "
                f"{ {k: sdp_status.count(k) for k in sorted(set(sdp_status))} }; api retried the SDP on "
                f"{retries}/{len(iters)}")
        if rel_diffs:
            line += (f"; naive cvxpy {m['naive']:.0f} ms ({100 * m['compile'] / m['naive']:.0f}% compile), "
                     f"ratio {m['naive'] / m['total']:.1f}x; dual value -y(Z00==1) vs ours: median rel diff "
                     f"{med(rel_diffs):.1e}, max {max(rel_diffs):.1e}, absolute (trace(sC) = 1) max "
                     f"{max(abs_diffs):.1e} (vs our certified bound: median "
                     f"{med(rel_vs_bound):.1e}, max {max(rel_vs_bound):.1e}); cvxpy statuses "
                     f"{sorted(set(statuses))}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
