"""Diagnostic: which local starts make the fast path's LM land in the SDP's certified optimum?

    .venv/bin/python experiments/fast_starts.py [--instances 200] [--cache DIR] [--certify]

For seeded instances at the seed default (0.5 px, N=10, FOV 100) and the hard setting (2 px, N=8,
FOV 60), the SDP optimum (solve_relative_pose(method="sdp"), ~0.4 s each) is cached as .npz in
--cache. For each start strategy, on the instances the SDP certifies: the fraction where
refine_lm_essential from the strategy's first start reaches the SDP cost (relative 1e-6), the fraction
with its fallback starts too (tried in order while the previous one missed: the certificate plays
that role in essential16.pipeline.solve_fast), and the median extra wall time over the plain linear start (start
generation + the LMs actually run; the certificate's time is not included).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from relpose_ros.certificate.bound import is_certified
from relpose_ros.certificate.essential16.pipeline import solve_fast
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import decompose_essential, reflect_about
from relpose_ros.geometry.so3 import GENERATORS, project_so3
from relpose_ros.linalg import trace_scale
from relpose_ros.local import starts as S
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_cost as cost
from relpose_ros.problem import essential_data_matrix, validate_bearings

SETTINGS = {"default": {}, "hard": {"sigma_px": 2.0, "num_points": 8, "fov_deg": 60.0}}
LABELS = {"default": "seed default (0.5 px, N=10, FOV 100)", "hard": "hard (2 px, N=8, FOV 60)"}


def sdp_optimum(setting: str, seed: int, cache: str):
    path = os.path.join(cache, f"sdp_{setting}_{seed}.npz")
    if not os.path.exists(path):
        inst = make_instance(seed=seed, **SETTINGS[setting])
        r = solve_relative_pose(inst.f1, inst.f2, method="sdp")
        nan = np.full((3, 3), np.nan)
        np.savez(path, certified=r.certified, status=r.status, cost=r.cost,
                 optimum_certified=r.optimum_certified,
                 R=r.R if r.R is not None else nan, t=r.t if r.t is not None else nan[0])
    d = np.load(path)
    return bool(d["certified"]), float(d["cost"])


# ------------------------------------------------------------------ candidate generators (C_E scaled)
def _eig(CE):
    return np.linalg.eigh(CE)[1]


def _unvec(v):
    return v.reshape(3, 3, order="F")


def reduced(CE, Rs):
    """(lambda_min(M(R)), t) per rotation: Kneip-Lynen's reduced cost on C_E."""
    A = np.einsum("kab,nbc->nkac", GENERATORS, Rs).transpose(0, 1, 3, 2).reshape(-1, 3, 9).transpose(0, 2, 1)
    w, V = np.linalg.eigh(np.einsum("kia,ij,kjb->kab", A, CE, A))
    return w[:, 0], V[:, :, 0]


def by_reduced(CE, Rs):
    lam, T = reduced(CE, np.asarray(Rs))
    return [(Rs[i], T[i]) for i in np.argsort(lam)]


def g_linear(CE, p):
    return [decompose_essential(_unvec(_eig(CE)[:, 0]))[0]]


def g_twisted(CE, p):
    d = decompose_essential(_unvec(_eig(CE)[:, 0]))
    return [d[0], d[2]]  # R and P_t R: the same e up to sign (seed eq. 21), so the same LM path


def g_eig3(CE, p):
    V = _eig(CE)
    return by_reduced(CE, [decompose_essential(_unvec(V[:, i]))[0][0] for i in range(3)])


def g_7pt(CE, p):
    V = _eig(CE)
    F1, F2 = _unvec(V[:, 0]), _unvec(V[:, 1])
    xs = np.array([-1.0, 0.0, 1.0, 2.0])
    c = np.polyfit(xs, [np.linalg.det(F1 + x * F2) for x in xs], 3)
    Es = [F1] + [F1 + r.real * F2 for r in np.roots(c) if abs(r.imag) < 1e-8 * max(1.0, abs(r))]
    return by_reduced(CE, [decompose_essential(E)[0][0] for E in Es])


def g_kabsch(CE, p):
    return by_reduced(CE, [project_so3(p.f1.T @ p.f2)])


_SMALL = None


def g_around(CE, p):
    global _SMALL
    if _SMALL is None:
        from scipy.spatial.transform import Rotation
        rng = np.random.default_rng(1)
        ax = rng.normal(size=(24, 3))
        ax /= np.linalg.norm(ax, axis=1, keepdims=True)
        _SMALL = Rotation.from_rotvec(ax * np.radians(25.0)).as_matrix()
    R0, t0 = g_linear(CE, p)[0]
    Rs = np.concatenate([R0[None], R0 @ _SMALL, reflect_about(t0) @ R0 @ _SMALL])
    return by_reduced(CE, list(Rs))


_GRID = None


def g_grid_batch(CE, p, n=200, iters=3):
    global _GRID
    if _GRID is None:
        from scipy.spatial.transform import Rotation
        _GRID = Rotation.random(n, random_state=0).as_matrix()
    lam, T = reduced(CE, _GRID)
    # canonical frames of (R, t): U with U e3 = t, V = R^T U
    a = np.where(np.abs(T[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    b1 = np.cross(T, a)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    U = np.stack([b1, np.cross(T, b1), T], axis=2)
    V = np.swapaxes(_GRID, 1, 2) @ U
    U, V, f = S.batch_lm(CE, U, V, iters)
    o = np.argsort(f)[:2]
    return [(U[k] @ V[k].T, U[k][:, 2]) for k in o]


def g_null3_reduced(CE, p, n=64):
    U, V = S.frames_from_essentials(S.null_space_candidates(CE, n))
    return by_reduced(CE, list(U @ np.swapaxes(V, 1, 2)))[:2]


def null3(n, schedule):
    return lambda CE, p: S.essential_starts(CE, n=n, schedule=schedule)


STRATEGIES = {
    "linear (current)": (g_linear, 1),
    "4 decompositions / twisted pair of linear E": (g_twisted, 2),
    "3 smallest eigvecs, screened by lambda_min(M(R))": (g_eig3, 2),
    "7-point det=0 roots (+linear), screened": (g_7pt, 2),
    "rotation-only Kabsch, t from M(R)": (g_kabsch, 1),
    "49 rotations 25 deg around linear R and P_t R, screened": (g_around, 2),
    "64 null3 candidates, screened by lambda_min(M(R)), no descent": (g_null3_reduced, 2),
    "200 random rotations + 3 batched LM steps": (g_grid_batch, 2),
    "16 null3 + 3 batched LM steps": (null3(16, ((3, 2),)), 2),
    "32 null3 + 2 steps, best 8 + 2 steps": (null3(32, ((2, 8), (2, 2))), 2),
    "64 null3 + 2 steps (best 2)": (null3(64, ((2, 2),)), 2),
    "64 null3 + 2 steps, best 8 + 2 steps [essential_starts default]": (null3(64, ((2, 8), (2, 2))), 2),
    "128 null3 + 2 steps (best 2)": (null3(128, ((2, 2),)), 2),
}
POLICY = "policy: linear first; essential_starts()[0], [1] only if it misses"


def run_lms(CE, starts, fs, k):
    """LMs from the first k starts, in order, until one reaches fs. Returns (first_ok, any_ok)."""
    oks = [False]
    for R0, t0 in starts[:k]:
        R, t, _ = refine_lm_essential(CE, R0, t0)
        oks.append(cost(CE, R, t) <= fs * (1 + 1e-6) + 1e-15)
        if oks[-1]:
            break
    return oks[1] if len(oks) > 1 else False, any(oks)


def sdp_certified(setting: str, args):
    """(f_sdp, problem) for the seeds of args whose SDP optimum is certified."""
    for s in range(args.first_seed, args.first_seed + args.instances):
        certified, f_sdp = sdp_optimum(setting, s, args.cache)
        if certified:
            inst = make_instance(seed=s, **SETTINGS[setting])
            yield f_sdp, validate_bearings(inst.f1, inst.f2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--cache", default="/tmp/relpose_fast_starts", help="folder of the cached SDP optima")
    ap.add_argument("--certify", action="store_true",
                    help="also run solve_fast (LM + certificate) with the candidate start policies")
    args = ap.parse_args(argv)
    os.makedirs(args.cache, exist_ok=True)
    with threadpool_limits(1):  # matrices here are at most 40x40: threads only add overhead
        run(args)
    return 0


def run(args) -> None:
    names = list(STRATEGIES) + [POLICY]
    for setting in SETTINGS:
        first = {k: 0 for k in names}
        anyok = {k: 0 for k in names}
        extra = {k: [] for k in names}
        n_cert = 0
        for f_sdp, p in sdp_certified(setting, args):
            n_cert += 1
            CE = essential_data_matrix(p.f1, p.f2, p.weights)
            fs = f_sdp * trace_scale(CE)
            CE = CE * trace_scale(CE)
            t0 = time.perf_counter()
            lin_ok = run_lms(CE, g_linear(CE, p), fs, 1)[0]
            t_base = time.perf_counter() - t0
            for name, (gen, k) in STRATEGIES.items():
                t0 = time.perf_counter()
                st = gen(CE, p)
                ok1 = run_lms(CE, st, fs, 1)[0]
                dt = time.perf_counter() - t0
                okk = ok1 or (k > 1 and run_lms(CE, st[1:], fs, k - 1)[1])
                first[name] += ok1
                anyok[name] += okk
                extra[name].append(dt - t_base)
            # policy: the linear start (already timed as t_base), essential_starts only on a miss
            t0 = time.perf_counter()
            ok = lin_ok
            if not ok:
                ok = run_lms(CE, S.essential_starts(CE), fs, 2)[1]
            extra[POLICY].append(time.perf_counter() - t0)
            first[POLICY] += lin_ok
            anyok[POLICY] += ok
        print(f"\n## {LABELS[setting]}: {n_cert} of {args.instances} instances (seeds {args.first_seed}.."
              f"{args.first_seed + args.instances - 1}) certified by sdp")
        print("| start strategy | LM from starts[0] reaches sdp optimum | with fallback start(s) "
              "| median extra ms | mean extra ms |")
        print("|---|---|---|---|---|")
        for k in names:
            e = 1e3 * np.asarray(extra[k])
            print(f"| {k} | {100 * first[k] / n_cert:.1f}% | {100 * anyok[k] / n_cert:.1f}% "
                  f"| {np.median(e):+.2f} | {np.mean(e):+.2f} |")
        if args.certify:
            certify(setting, args)


def certify(setting: str, args) -> None:
    """solve_fast end to end (LM + dual certificate; no degeneracy labels) per start policy."""
    policies = {
        "linear start (current)": lambda CE: [linear_start(CE)],
        "essential_starts()[:1]": lambda CE: S.essential_starts(CE)[:1],
        "essential_starts() (both)": lambda CE: S.essential_starts(CE),
        "linear, then essential_starts() on failure": None,
    }
    n_cert, ok, times = 0, {k: 0 for k in policies}, {k: [] for k in policies}
    for _, p in sdp_certified(setting, args):
        n_cert += 1
        for name, pol in policies.items():
            t0 = time.perf_counter()
            CE = essential_data_matrix(p.f1, p.f2, p.weights)
            if pol is None:
                out = solve_fast(CE)
                if not is_certified(out.cost, out.lower_bound, 1e-9, 1e-6):
                    out = solve_fast(CE, starts=S.essential_starts(CE))
            else:
                out = solve_fast(CE, starts=pol(CE))
            times[name].append(time.perf_counter() - t0)
            ok[name] += is_certified(out.cost, out.lower_bound, 1e-9, 1e-6)
    print(f"\nsolve_fast certified (cost vs its own bound, before degeneracy labels), {n_cert} "
          "sdp-certified instances:")
    print("| policy | certified | median ms | mean ms |\n|---|---|---|---|")
    for k in policies:
        print(f"| {k} | {100 * ok[k] / n_cert:.1f}% | {1e3 * np.median(times[k]):.2f} "
              f"| {1e3 * np.mean(times[k]):.2f} |")


if __name__ == "__main__":
    raise SystemExit(main())
