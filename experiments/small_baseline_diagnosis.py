"""Why the refinement was worse than PoseLib at small baselines with outliers, and why its covariance
was optimistic there: the measurements behind docs/accuracy.md, "Small baselines with outliers".

    .venv/bin/python experiments/small_baseline_diagnosis.py support --T 0.015 --outliers 0.3
    .venv/bin/python experiments/small_baseline_diagnosis.py basins --T 0.015 --outliers 0.3 [--mixture]
    .venv/bin/python experiments/small_baseline_diagnosis.py window --T 0.2 --outliers 0.3 --instances 100

N 100, sigma 1 px, f 800 px, FOV 60 deg, depth 1-4 m, threshold 1 px, solve_relative_pose(robust=
"ransac"). support: main's refinement (prune_rounds=0) on the same consensus: outliers in its support,
their parallax against the inliers', the published direction sigma, and the t-direction error refitted
without the true outliers and from the ground truth. basins: every refinement start converged on the
final support; the other minima's cost above the published one in units of sigma^2 (how many within
chi2_5(0.95)), and with --mixture the direction coverage of the covariance widened by the basins
(weights exp(-delta / 2)). window: coverage of the published covariance against the same refinement
on the true inliers only, and the least-squares fit of all true inliers with its Gauss-Newton
covariance (the window's and the loss' share of the coverage shortfall).
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.stats

from relpose_ros.bench.coverage import coverage, mahalanobis
from relpose_ros.bench.metrics import direction_error_deg
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import decompose_essential
from relpose_ros.geometry.so3 import log_so3, tangent_basis
from relpose_ros.local.covariance import UNOBSERVABLE_VARIANCE, _embed, direction_sigma_deg, sampson_covariance
from relpose_ros.local.refinement import DEFAULT_LOSS, refine_certified, translation_starts
from relpose_ros.local.sampson import refine, residuals

F = 800.0


def _solve(seed, T, outliers, prune_rounds=None):
    inst = make_instance(seed, num_points=100, sigma_px=1.0, fov_deg=60, translation=T, min_depth=1, max_depth=4,
                         outlier_ratio=outliers, focal_px=F)
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=F, threshold_px=1.0)
    if not res.refined or res.status in ("pure_rotation", "ambiguous"):
        return inst, res, None, []
    starts = [decompose_essential(res.info["consensus_E"])[0]]
    kw = {} if prune_rounds is None else {"prune_rounds": prune_rounds}
    ref = refine_certified(inst.f1, inst.f2, res.R_certified, res.t_certified, 1.0 / F, None, starts, DEFAULT_LOSS,
                           **kw)
    return inst, res, ref, starts


def support(args):
    rows = []
    for s in range(args.instances):
        inst, res, ref, _ = _solve(s, args.T, args.outliers, prune_rounds=0)
        if ref is None:
            continue
        sup = ref.support
        cov = sampson_covariance(inst.f1[sup], inst.f2[sup], ref.R, ref.t, None, ref.scale, DEFAULT_LOSS)
        clean = sup & ~inst.outliers
        fits = [refine(inst.f1[clean], inst.f2[clean], R0, t0, ref.scale, None, DEFAULT_LOSS, "angular", 50)
                for R0, t0 in ((ref.R, ref.t), (inst.R, inst.t))]
        disp = np.linalg.norm(inst.f1 - inst.f2 @ inst.R.T, axis=1) * F
        n_out = int((sup & inst.outliers).sum())
        rows.append((n_out, direction_error_deg(ref.t, inst.t), *(direction_error_deg(f[1], inst.t) for f in fits),
                     direction_sigma_deg(cov, ref.t)))
        print(f"seed {s:3d}: outliers in support {n_out}, their parallax [px] "
              f"{np.round(disp[sup & inst.outliers]).tolist()}, inliers' median {np.median(disp[~inst.outliers]):.1f}; "
              f"t-dir err {rows[-1][1]:.1f}, without the outliers {rows[-1][2]:.1f}, from the truth {rows[-1][3]:.1f}; "
              f"direction sigma {rows[-1][4]:.2f} deg", flush=True)
    a = np.asarray(rows)
    has = a[:, 0] > 0
    print(f"\ninstances with an outlier in the support: {int(has.sum())}/{len(a)} (median {np.median(a[:, 0]):g}, mean "
          f"{a[:, 0].mean():.2f}); t-direction median {np.median(a[:, 1]):.1f} deg, without the true outliers "
          f"{np.median(a[:, 2]):.1f}, from the ground truth {np.median(a[:, 3]):.1f}; direction sigma median "
          f"{np.median(a[has, 4]):.2f} deg with an outlier in the support, {np.median(a[~has, 4]):.2f} without")


def _basins(inst, res, ref, starts):
    """Distinct converged minima (> 1 deg in t) other than the published one: (delta in sigma^2, R, t)."""
    sup = ref.support
    F1, F2 = inst.f1[sup], inst.f2[sup]
    e = residuals(F1, F2, ref.R, ref.t)
    sig2 = float(e @ e) / (len(e) - 5)
    cands = translation_starts(F1, F2, res.R_certified) + translation_starts(F1, F2, ref.R) + starts
    seen, out = [ref.t], []
    for R0, t0 in cands + [(res.R_certified, res.t_certified)]:
        R, t, c, _, _ = refine(F1, F2, R0, t0, ref.scale, None, DEFAULT_LOSS, "angular", 50)
        if any(min(direction_error_deg(t, u), direction_error_deg(-t, u)) < 1.0 for u in seen):
            continue
        seen.append(t)
        out.append(((c - ref.geometric_cost) / sig2, R, t))
    return out


def _mixture(cov, R0, t0, basins):
    """cov widened by the basins: Sigma + sum_k pi_k d_k d_k^T in the 5 tangent coordinates at (R0, t0)."""
    B = tangent_basis(t0)
    M = np.zeros((6, 5))
    M[:3, 3:], M[3:, :3] = B, np.eye(3)
    S = M.T @ cov @ M
    w = [1.0] + [np.exp(-max(d, 0.0) / 2) for d, _, _ in basins]
    dev = [np.zeros(5)] + [np.concatenate([log_so3(R @ R0.T), B.T @ (t if t @ t0 > 0 else -t)]) for _, R, t in basins]
    w = np.asarray(w) / np.sum(w)
    return _embed(S + sum(wk * np.outer(d, d) for wk, d in zip(w, dev)), t0, UNOBSERVABLE_VARIANCE)


def basins(args):
    q = scipy.stats.chi2.ppf(0.95, 5)
    near = lower = n = 0
    nearest, maha = [], {"published": [], "mixture": []}
    for s in range(args.instances):
        inst, res, ref, starts = _solve(s, args.T, args.outliers)
        if ref is None:
            continue
        n += 1
        bs = _basins(inst, res, ref, starts)
        ds = [d for d, _, _ in bs]
        near += any(d < q for d in ds)
        lower += any(d < 0 for d in ds)
        if ds:
            nearest.append(min(ds))
        if args.mixture:
            for name, cov in (("published", res.covariance), ("mixture", _mixture(res.covariance, res.R, res.t, bs))):
                maha[name].append(mahalanobis(cov, res.R, res.t, inst.R, inst.t)[1])
    med = np.median(nearest) if nearest else np.nan
    print(f"T={args.T} m, {args.outliers:.0%} out: another minimum within chi2_5(0.95) = {q:.1f} in {near}/{n}; "
          f"a lower one than the published in {lower}; median delta to the nearest {med:.1f}")
    for name, m in maha.items():
        if m:
            print(f"  direction coverage 1/2/3 sigma, {name}: {[round(100 * x) for x in coverage(m, 2)]} %")


def window(args):
    out = {k: ([], []) for k in ("published", "same refinement, true inliers only", "least squares, all true inliers")}
    for s in range(args.instances):
        inst, res, ref, starts = _solve(s, args.T, args.outliers)
        if ref is None:
            continue
        w = (~inst.outliers).astype(float)
        orc = refine_certified(inst.f1, inst.f2, res.R_certified, res.t_certified, 1.0 / F, w, starts, DEFAULT_LOSS)
        m = ~inst.outliers
        R, t, _, _, _ = refine(inst.f1[m], inst.f2[m], inst.R, inst.t, 1.0, None, "squared", "angular", 50)
        fits = ((res.R, res.t, res.covariance),
                (orc.R, orc.t, sampson_covariance(inst.f1[orc.support], inst.f2[orc.support], orc.R, orc.t, None,
                                                  orc.scale, DEFAULT_LOSS)),
                (R, t, sampson_covariance(inst.f1[m], inst.f2[m], R, t)))
        for k, (Rk, tk, cov) in zip(out, fits):
            r, d = mahalanobis(cov, Rk, tk, inst.R, inst.t)
            out[k][0].append(r)
            out[k][1].append(d)
    for k, (r, d) in out.items():
        print(f"{k}: rotation 1/2/3 sigma {[round(100 * x) for x in coverage(r, 3)]} %, direction "
              f"{[round(100 * x) for x in coverage(d, 2)]} %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("support", "basins", "window"))
    ap.add_argument("--T", type=float, default=0.015)
    ap.add_argument("--outliers", type=float, default=0.3)
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--mixture", action="store_true", help="basins: also the coverage of the widened covariance")
    args = ap.parse_args(argv)
    {"support": support, "basins": basins, "window": window}[args.what](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
