"""Calibration of the published covariance: how often the truth lies inside its 1/2/3-sigma regions.

    relpose_bench coverage [--instances 100] [--grids baseline narrow_fov] [--plot coverage.png]

Per cell of the accuracy grids (bench/sweeps.py ACCURACY_GRIDS: baseline T 1.5 cm - 1 m at FOV 60 deg,
f 800 px; narrow FOV 20 - 40 deg at f 1500 px; each with 0% and 30% outliers; N 100, sigma 1 px, depth
1-4 m), the full pipeline solve_relative_pose(robust="ransac", focal_px, threshold_px=1) and the 6x6
covariance the node publishes with its pose (ros/pose_covariance.py: the refinement's Sampson
covariance), against the ground truth: the squared Mahalanobis distance of the rotation error (3 dof)
and of the translation-direction error in the tangent plane of t (2 dof), and the fraction of
instances inside the chi-square 68.27 / 95.45 / 99.73 % quantiles. A calibrated covariance gives
about those fractions; lower means optimistic. Also the same for the epipolar (algebraic) cost's
Gauss-Newton covariance at the published pose, for comparison. Instances labelled pure_rotation,
ambiguous, no_consensus or without a pose are counted and left out. Also counted: the certified
results more than 1 deg from the truth, and how many of those lie outside the published rotation
3-sigma region.
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.stats

from relpose_ros.bench.sweeps import CELL_KEYS, accuracy_cells
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import log_so3, rotation_angle_deg, tangent_basis
from relpose_ros.local.covariance import relative_pose_covariance
from relpose_ros.progress import progress
from relpose_ros.ros.pose_covariance import pose_covariance

LEVELS = (0.6827, 0.9545, 0.9973)
SKIPPED = ("pure_rotation", "ambiguous", "no_consensus")  # no pose to fuse (no_consensus: none published)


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


def cell_label(grid: str, setting: dict) -> str:
    """'T 5 cm, 30% out' (baseline grid) or 'FOV 20°, 30% out' (narrow-FOV grid)."""
    head = f"T {100 * setting['translation']:g} cm" if grid == "baseline" else f"FOV {setting['fov_deg']:g}°"
    return f"{head}, {setting['outlier_ratio']:.0%} out"


def run_cell(grid: str, setting: dict, instances: int, show: bool) -> dict:
    rows = {"published": ([], []), "epipolar": ([], [])}
    skipped, far, far_outside = 0, 0, 0  # far: certified > 1 deg from the truth
    focal, label = setting["focal_px"], cell_label(grid, setting)
    for s in progress(range(instances), label=label, enabled=show):
        inst = make_instance(s, **setting)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=focal, threshold_px=1.0)
        if res.R is None or res.status in SKIPPED:
            skipped += 1
            continue
        sel = res.inliers
        covs = {"published": pose_covariance(res, inst.f1, inst.f2),
                "epipolar": relative_pose_covariance(inst.f1[sel], inst.f2[sel], res.R, res.t)}
        for name, cov in covs.items():
            r, d = mahalanobis(cov, res.R, res.t, inst.R, inst.t)
            rows[name][0].append(r)
            rows[name][1].append(d)
        if res.certified and rotation_angle_deg(inst.R, res.R) > 1.0:
            far += 1
            far_outside += rows["published"][0][-1] > scipy.stats.chi2.ppf(LEVELS[2], 3)
    out = {"grid": grid, "label": label, "n": instances - skipped, "skipped": skipped, "certified_far": far,
           "certified_far_outside_3sigma": int(far_outside), **{k: setting[k] for k in CELL_KEYS[grid]}}
    for name, (mr, md) in rows.items():
        out[name] = {"rotation": coverage(mr, 3), "direction": coverage(md, 2)} if mr else None
    return out


def format_rows(results: list[dict]) -> str:
    head = ("| cell | n (skipped) | covariance | rotation 1σ / 2σ / 3σ [%] | direction 1σ / 2σ / 3σ [%] "
            "| certified > 1° off (of them beyond the rotation 3σ) |\n|---|---|---|---|---|---|")
    lines = [head]
    for r in results:
        for name in ("published", "epipolar"):
            c = r[name]
            if c is None:
                continue
            pct = [" / ".join(f"{100 * x:.0f}" for x in c[k]) for k in ("rotation", "direction")]
            far = (f"{r['certified_far']} ({r['certified_far_outside_3sigma']})" if name == "published" else "")
            lines.append(f"| {r['label']} | {r['n']} ({r['skipped']}) | {name} | {pct[0]} | {pct[1]} | {far} |")
    return "\n".join(lines)


def plot(results: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(max(10, 0.9 * len(results) + 2), 3.6), sharey=True)
    x = np.arange(len(results))
    for ax, block in zip(axes, ("rotation", "direction")):
        for k, (p, mark) in enumerate(zip(LEVELS, ("o", "s", "^"))):
            for name, style in (("published", "-"), ("epipolar", ":")):
                y = np.array([100 * r[name][block][k] if r[name] else np.nan for r in results])
                for g, grid in enumerate(dict.fromkeys(r["grid"] for r in results)):  # one line per grid
                    sel = np.array([r["grid"] == grid for r in results])
                    ax.plot(x[sel], y[sel], style, marker=mark, color=f"C{k}",
                            label=None if g else f"{name} {['1σ', '2σ', '3σ'][k]}")
            ax.axhline(100 * p, color=f"C{k}", lw=0.8, alpha=0.5)
        ax.set_xticks(x, [r["label"].replace(", ", "\n").replace(" out", "") for r in results], fontsize=7)
        ax.set_title(f"{block}: truth inside the region [%]")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench coverage", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--grids", nargs="*", default=[], help="accuracy grids: baseline, narrow_fov (default: both)")
    ap.add_argument("--plot", default=None, help="PNG of the coverage per cell")
    ap.add_argument("--no-progress", dest="show", action="store_false", help="no progress bar")
    args = ap.parse_args(argv)
    if args.instances < 1:
        raise ValueError(f"--instances must be >= 1, got {args.instances}")
    results = [run_cell(grid, setting, args.instances, args.show) for grid, setting in accuracy_cells(args.grids)]
    print(format_rows(results))
    if args.plot:
        plot(results, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
