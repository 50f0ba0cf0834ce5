"""Calibration of the published covariance: how often the truth lies inside its 1/2/3-sigma regions.

    relpose_bench coverage [--instances 100] [--plot coverage.png]

Per cell (baseline T, outlier ratio; N 100, sigma 1 px, f 800 px, FOV 60 deg, depth 1-4 m), the full
pipeline solve_relative_pose(robust="ransac", focal_px, threshold_px=1) and the 6x6 covariance the
node publishes with its pose (ros/pose_covariance.py: the refinement's Sampson covariance), against
the ground truth: the squared Mahalanobis distance of the rotation error (3 dof) and of the
translation-direction error in the tangent plane of t (2 dof), and the fraction of instances inside
the chi-square 68.27 / 95.45 / 99.73 % quantiles. A calibrated covariance gives about those
fractions; lower means optimistic. Also the same for the epipolar (algebraic) cost's Gauss-Newton
covariance at the published pose, for comparison. Instances labelled pure_rotation, ambiguous or
without a pose are counted and left out.
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.stats

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import log_so3, tangent_basis
from relpose_ros.local.covariance import relative_pose_covariance
from relpose_ros.progress import progress
from relpose_ros.ros.pose_covariance import pose_covariance

FOCAL = 800.0
LEVELS = (0.6827, 0.9545, 0.9973)
CELLS = [(T, o) for o in (0.0, 0.3) for T in (0.015, 0.05, 0.2, 1.0)]


def mahalanobis(cov: np.ndarray, R_est, t_est, R_gt, t_gt) -> tuple[float, float]:
    """Squared Mahalanobis distances of the rotation error (left perturbation, 3 dof) and of the
    direction error in the tangent plane of t_est (2 dof) under the 6x6 (position, rotation) cov."""
    d = log_so3(R_gt @ R_est.T)
    B = tangent_basis(t_est)
    u = B.T @ (t_gt / np.linalg.norm(t_gt))
    return float(d @ np.linalg.solve(cov[3:, 3:], d)), float(u @ np.linalg.solve(B.T @ cov[:3, :3] @ B, u))


def coverage(m: list[float], dof: int) -> list[float]:
    """Fractions of m inside the chi-square(dof) quantiles LEVELS."""
    a = np.asarray(m)
    return [float(np.mean(a <= scipy.stats.chi2.ppf(p, dof))) for p in LEVELS]


def run_cell(T: float, outliers: float, instances: int, show: bool) -> dict:
    rows = {"published": ([], []), "epipolar": ([], [])}
    skipped = 0
    for s in progress(range(instances), label=f"T={T} m, {outliers:.0%} out", enabled=show):
        inst = make_instance(s, num_points=100, sigma_px=1.0, fov_deg=60, translation=T, min_depth=1,
                             max_depth=4, outlier_ratio=outliers, focal_px=FOCAL)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=FOCAL, threshold_px=1.0)
        if res.R is None or res.status in ("pure_rotation", "ambiguous"):
            skipped += 1
            continue
        sel = res.inliers
        covs = {"published": pose_covariance(res, inst.f1, inst.f2),
                "epipolar": relative_pose_covariance(inst.f1[sel], inst.f2[sel], res.R, res.t)}
        for name, cov in covs.items():
            r, d = mahalanobis(cov, res.R, res.t, inst.R, inst.t)
            rows[name][0].append(r)
            rows[name][1].append(d)
    out = {"T": T, "outliers": outliers, "n": instances - skipped, "skipped": skipped}
    for name, (mr, md) in rows.items():
        out[name] = {"rotation": coverage(mr, 3), "direction": coverage(md, 2)} if mr else None
    return out


def format_rows(results: list[dict]) -> str:
    head = ("| cell | n (skipped) | covariance | rotation 1σ / 2σ / 3σ [%] | direction 1σ / 2σ / 3σ [%] |\n"
            "|---|---|---|---|---|")
    lines = [head]
    for r in results:
        for name in ("published", "epipolar"):
            c = r[name]
            if c is None:
                continue
            pct = [" / ".join(f"{100 * x:.0f}" for x in c[k]) for k in ("rotation", "direction")]
            lines.append(f"| T={r['T']} m, {r['outliers']:.0%} out | {r['n']} ({r['skipped']}) | {name} | "
                         f"{pct[0]} | {pct[1]} |")
    return "\n".join(lines)


def plot(results: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    x = np.arange(len(results))
    for ax, block in zip(axes, ("rotation", "direction")):
        for k, (p, mark) in enumerate(zip(LEVELS, ("o", "s", "^"))):
            for name, style in (("published", "-"), ("epipolar", ":")):
                y = [100 * r[name][block][k] if r[name] else np.nan for r in results]
                ax.plot(x, y, style, marker=mark, color=f"C{k}",
                        label=f"{name} {['1σ', '2σ', '3σ'][k]}")
            ax.axhline(100 * p, color=f"C{k}", lw=0.8, alpha=0.5)
        ax.set_xticks(x, [f"{r['T']} m\n{r['outliers']:.0%}" for r in results])
        ax.set_title(f"{block}: truth inside the region [%]")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench coverage", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--plot", default=None, help="PNG of the coverage per cell")
    ap.add_argument("--no-progress", dest="show", action="store_false", help="no progress bar")
    args = ap.parse_args(argv)
    if args.instances < 1:
        raise ValueError(f"--instances must be >= 1, got {args.instances}")
    results = [run_cell(T, o, args.instances, args.show) for T, o in CELLS]
    print(format_rows(results))
    if args.plot:
        plot(results, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
