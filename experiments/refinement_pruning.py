"""The refinement's deletion test (local/refinement.py) on and off, same consensus, paired, on
relpose_bench's accuracy grids: errors, pose AUC@5 and the coverage of the refinement's covariance.

For every instance: solve_relative_pose(robust="ransac", focal_px=f, threshold_px=c) once (the
pipeline's default, deletion test on); then refine_certified from the same certified optimum and
the consensus' 5-point model with prune_rounds=0 ("off"). Per cell and variant: rotation /
t-direction medians [deg], AUC@5 [%], the fraction of instances whose ground truth is inside the
covariance's 1 / 3 sigma regions (rotation 3 dof, direction 2 dof; ideal 68 / 99.7 %), the median
direction_sigma_deg, and on how many instances "on" has the lower pose error (ties: |difference| <= 1e-6 deg, left out).

    .venv/bin/python experiments/refinement_pruning.py --threshold-px 1 --instances 40 [--grids baseline]
"""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.bench.coverage import coverage, mahalanobis
from relpose_ros.bench.metrics import direction_error_deg, pose_auc, rotation_error_deg
from relpose_ros.bench.sweeps import accuracy_cells, cell_label
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import decompose_essential
from relpose_ros.local.covariance import direction_sigma_deg, sampson_covariance
from relpose_ros.local.refinement import DEFAULT_LOSS, refine_certified

VARIANTS = ("off", "on")


def _row(inst, R, t, cov):
    r, d = mahalanobis(cov, R, t, inst.R, inst.t)
    re, te = rotation_error_deg(R, inst.R), direction_error_deg(t, inst.t)
    return dict(rot=re, dir=te, pose=max(re, te), m_rot=r, m_dir=d, sigma=direction_sigma_deg(cov, t))


def run_cell(cfg, instances, threshold_px):
    gen = {k: v for k, v in cfg.items() if k != "focal_px"}
    f = cfg["focal_px"]
    out = {k: [] for k in VARIANTS}
    for s in range(instances):
        inst = make_instance(s, focal_px=f, **gen)
        res = solve_relative_pose(inst.f1, inst.f2, "auto", robust="ransac", focal_px=f, threshold_px=threshold_px)
        if not res.refined:
            continue
        starts = [decompose_essential(res.info["consensus_E"])[0]] if res.info.get("consensus_E") is not None else []
        off = refine_certified(inst.f1, inst.f2, res.R_certified, res.t_certified, threshold_px / f, None, starts,
                               DEFAULT_LOSS, prune_rounds=0)
        sel = off.support
        cov = sampson_covariance(inst.f1[sel], inst.f2[sel], off.R, off.t, None, off.scale, DEFAULT_LOSS)
        out["off"].append(_row(inst, off.R, off.t, cov))
        out["on"].append(_row(inst, res.R, res.t, res.covariance))
    return out


def summary(rows) -> str:
    rot = np.array([r["rot"] for r in rows])
    te = np.array([r["dir"] for r in rows])
    pose = np.maximum(rot, te)
    cr = coverage([r["m_rot"] for r in rows], 3)
    cd = coverage([r["m_dir"] for r in rows], 2)
    sig = np.median([r["sigma"] for r in rows])
    return (f"{np.median(rot):.3f} / {np.median(te):.3g} / {100 * pose_auc(list(pose))[0]:.1f} | "
            f"{100 * cr[0]:.0f} / {100 * cr[2]:.0f} | {100 * cd[0]:.0f} / {100 * cd[2]:.0f} | {sig:.2g}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threshold-px", type=float, default=1.0)
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--grids", nargs="*", default=[])
    args = ap.parse_args(argv)
    print(f"threshold {args.threshold_px:g} px; per variant: rot med / t-dir med [deg] / AUC@5 [%] | rotation "
          "coverage 1σ / 3σ [%] | direction coverage 1σ / 3σ [%] | median direction σ [deg]")
    print("| cell | n | off | | | | on | | | | on: lower pose error in |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    pooled: dict = {}
    for grid, cfg in accuracy_cells(args.grids):
        out = run_cell(cfg, args.instances, args.threshold_px)
        d = np.array([b["pose"] - a["pose"] for a, b in zip(out["off"], out["on"])])
        d = d[np.isfinite(d) & (np.abs(d) > 1e-6)]
        pooled.setdefault(grid, []).extend(d)
        print(f"| {cell_label(dict(cfg, grid=grid))} | {len(out['on'])} | {summary(out['off'])} | "
              f"{summary(out['on'])} | {int(np.sum(d < 0))}/{d.size} |", flush=True)
    for grid, d in pooled.items():
        d = np.asarray(d)
        print(f"pooled {grid}: on lower pose error in {int(np.sum(d < 0))}/{d.size} "
              "(ties: |difference| <= 1e-6 deg, left out)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
