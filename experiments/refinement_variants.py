"""Refinement variants on the same consensus and certified pose (paired), on relpose_bench's accuracy grids.

For every instance: solve_relative_pose(robust="ransac", focal_px=f, threshold_px=c) once; then the
refinement stage (local/refinement.py: refine_certified, noise_adaptive=False: the scale and window
given here) is re-run from its certified optimum and the consensus' 5-point model with each loss
scale / support window. "before" is the threshold-only rule the pipeline used before the noise
scale; the last variant is the pipeline's default now. Prints per cell the medians of the
rotation / t-direction error [deg] and the pose AUC@5 [%] of each variant.

    .venv/bin/python experiments/refinement_variants.py --threshold-px 1 --instances 40
"""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.bench.metrics import direction_error_deg, pose_auc, rotation_error_deg
from relpose_ros.bench.sweeps import accuracy_cells, cell_label
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import decompose_essential
from relpose_ros.local.refinement import SUPPORT_FACTOR, noise_scale, refine_certified
from relpose_ros.local.sampson import residuals

# name -> (loss, scale / c, window / scale); "adaptive": scale = MAD of the certified pose's residuals
# within 3c, clipped to [c/3, c], window 3 x scale
VARIANTS = {"before (Huber c, window 3c)": ("huber", 1.0, 3.0), "Huber 2c, window 3c": ("huber", 2.0, 1.5),
            "squared, window 3c": ("squared", 1.0, 3.0), "adaptive (Huber s, window 3s)": ("huber", None, 3.0),
            "now (Huber 2s, window 3s)": ("huber", -2.0, 1.5)}
# mult None / negative: scale = |mult| x s (1 for None), s = MAD of the certified pose's residuals within 3c,
# clipped to [c/3, c]; window = support factor x scale


def adaptive_scale(inst, res, c):
    e = np.abs(residuals(inst.f1, inst.f2, res.R_certified, res.t_certified))
    return noise_scale(e[e <= SUPPORT_FACTOR * c], c)


def run_cell(cfg, instances, threshold_px):
    gen = {k: v for k, v in cfg.items() if k != "focal_px"}
    f = cfg["focal_px"]
    c = threshold_px / f
    errs = {k: [] for k in VARIANTS}
    for s in range(instances):
        inst = make_instance(s, focal_px=f, **gen)
        res = solve_relative_pose(inst.f1, inst.f2, "auto", robust="ransac", focal_px=f, threshold_px=threshold_px)
        if res.R_certified is None or not res.refined:
            for k in errs:
                errs[k].append((np.inf, np.inf))
            continue
        starts = [decompose_essential(res.info["consensus_E"])[0]] if res.info.get("consensus_E") is not None else []
        for k, (kind, mult, window) in VARIANTS.items():
            scale = mult * c if mult is not None and mult > 0 else -(mult or -1.0) * adaptive_scale(inst, res, c)
            ref = refine_certified(inst.f1, inst.f2, res.R_certified, res.t_certified, scale, None, starts, kind,
                                   support_factor=window, noise_adaptive=False)
            errs[k].append((rotation_error_deg(ref.R, inst.R), direction_error_deg(ref.t, inst.t)))
    return errs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threshold-px", type=float, default=1.0)
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--grids", nargs="*", default=[])
    args = ap.parse_args(argv)
    print(f"threshold {args.threshold_px:g} px; per variant: rot med / t-dir med [deg] / AUC@5 [%]")
    print("| cell | " + " | ".join(VARIANTS) + " |")
    print("|---|" + "---|" * len(VARIANTS))
    pooled: dict = {}
    for grid, cfg in accuracy_cells(args.grids):
        errs = run_cell(cfg, args.instances, args.threshold_px)
        cells = []
        for k, v in errs.items():
            a = np.asarray(v)
            pooled.setdefault(grid, {}).setdefault(k, []).extend(np.maximum(a[:, 0], a[:, 1]))
            cells.append(f"{np.median(a[:, 0]):.3f} / {np.median(a[:, 1]):.3g} / "
                         f"{100 * pose_auc(list(np.maximum(a[:, 0], a[:, 1])))[0]:.1f}")
        print(f"| {cell_label(dict(cfg, grid=grid))} | " + " | ".join(cells) + " |", flush=True)
    print("\nPooled over each grid (all cells and seeds): median pose error [deg]; instances with a lower pose "
          "error than 'before' (ties left out)")
    print("| grid | " + " | ".join(VARIANTS) + " |")
    print("|---|" + "---|" * len(VARIANTS))
    for grid, by in pooled.items():
        ref = np.asarray(by[next(iter(VARIANTS))])
        cells = []
        for k in VARIANTS:
            e = np.asarray(by[k])
            d = (e - ref)[np.isfinite(e - ref) & (e != ref)]
            cells.append(f"{np.median(e):.3g}; lower in {int(np.sum(d < 0))}/{d.size}")
        print(f"| {grid} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
