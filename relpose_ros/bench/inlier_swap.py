"""Consensus vs refinement: each method's final step on its own inliers and on the other's, same run.

On every instance of relpose_bench's accuracy grids, ours (solve_relative_pose, auto, ransac) and
PoseLib (estimate_relative_pose) each run at their threshold; then both inlier sets are refitted
by the same two least-squares refinements:

Our sets: "ours" = res.inliers (|e| <= threshold for the published pose), "ours support" = the
pairs our Huber refinement weighs (|e| <= 3 noise scales, at most 3 thresholds).

- "ours LS": solve_relative_pose on the set alone, no robust mode (the certified optimum of the
  set, then the squared-loss Sampson refinement of all its pairs);
- "PoseLib LS": poselib.refine_relative_pose on the set, squared loss (TRIVIAL), started at
  PoseLib's estimate.

If a refinement gives the same error on both sets, the sets are equally good and any gap between
the two full pipelines comes from the final refinement; if it differs, from the consensus. Also
the sets themselves: size, true inliers kept (recall) and outliers let in.

    .venv/bin/python -m relpose_ros.bench.inlier_swap --grids baseline narrow_fov --instances 40 \\
        --ours-px 1 --poselib-px 3 --out docs/accuracy_run/inlier_swap.md
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from relpose_ros.bench.methods import build, opencv_to_ours
from relpose_ros.bench.metrics import direction_error_deg, pose_auc, pose_error_deg, rotation_error_deg
from relpose_ros.bench.sweeps import accuracy_cells, cell_label
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.refinement import support_window
from relpose_ros.local.sampson import residuals
from relpose_ros.progress import Progress

PINHOLE = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
SETS = ("ours", "ours support", "poselib")
VARIANTS = ("full", "ours LS", "PoseLib LS")


def _errors(R, t, inst) -> dict:
    if R is None:
        return {"rot": math.nan, "tdir": math.nan, "pose": math.inf}
    rot, tdir = rotation_error_deg(R, inst.R), direction_error_deg(t, inst.t)
    return {"rot": rot, "tdir": tdir, "pose": pose_error_deg(rot, tdir, False)}


def ours_ls(f1, f2, mask, focal_px, threshold_px):
    """Our certified solve + squared-loss Sampson refinement of the pairs in mask."""
    res = solve_relative_pose(f1[mask], f2[mask], "auto", focal_px=focal_px, threshold_px=threshold_px)
    return res.R, res.t


def poselib_ls(f1, f2, mask, init):
    """poselib.refine_relative_pose (squared loss) of the pairs in mask from PoseLib's pose init."""
    import poselib

    p1 = np.ascontiguousarray(f1[mask, :2] / f1[mask, 2:])
    p2 = np.ascontiguousarray(f2[mask, :2] / f2[mask, 2:])
    pose, _ = poselib.refine_relative_pose(p1, p2, init, PINHOLE, PINHOLE, {"loss_type": "TRIVIAL"})
    return opencv_to_ours(np.asarray(pose.R), np.asarray(pose.t))


def refinement_support(f1, f2, out, threshold):
    """The pairs our refinement weighs, |e| <= SUPPORT_FACTOR s with s the noise scale of the
    residuals within SUPPORT_FACTOR thresholds (local/refinement.py), here of the published pose
    (the refinement takes them at the certified one): res.inliers holds only |e| <= threshold."""
    if out.R is None:
        return None
    e = np.abs(residuals(f1, f2, out.R, out.t))
    return e <= support_window(e, threshold)


def run_instance(inst, focal_px, ours_px, poselib_px, ours, pl) -> list[dict]:
    """Rows (set, variant, errors, set statistics) of one instance."""
    f1, f2 = inst.f1, inst.f2
    out = {"ours": ours.run(f1, f2, None, {"focal_px": focal_px, "threshold_px": ours_px}),
           "poselib": pl.run(f1, f2, None, {"focal_px": focal_px, "threshold_px": poselib_px})}
    init = out["poselib"].info.get("poselib_pose") if out["poselib"].R is not None else None
    true = ~inst.outliers
    masks = {"ours": out["ours"].info.get("inliers"), "poselib": out["poselib"].info.get("inliers"),
             "ours support": refinement_support(f1, f2, out["ours"], ours_px / focal_px)}
    rows = []
    for name in SETS:
        mask = masks[name]
        stats = {"set": name, "n": 0, "recall": 0.0, "outliers_in": 0}
        if mask is not None and mask.sum() >= 8:
            stats.update(n=int(mask.sum()), recall=float(np.sum(mask & true) / max(true.sum(), 1)),
                         outliers_in=int(np.sum(mask & ~true)))
        source = out["poselib" if name == "poselib" else "ours"]
        poses = {"full": (source.R, source.t)}
        if stats["n"]:
            poses["ours LS"] = ours_ls(f1, f2, mask, focal_px, ours_px)
            poses["PoseLib LS"] = poselib_ls(f1, f2, mask, init) if init is not None else (None, None)
        for variant in VARIANTS:
            R, t = poses.get(variant, (None, None))
            rows.append(dict(stats, variant=variant, **_errors(R, t, inst)))
    return rows


def run(grids, instances: int, ours_px: float, poselib_px: float, progress: bool = True) -> list[dict]:
    found = build(["auto+ransac", "poselib"], note=lambda msg: None)
    if len(found) < 2:
        raise RuntimeError("poselib is not installed (pip install -r requirements-bench.txt)")
    ours, pl = found
    cells = accuracy_cells(grids)
    bar = Progress(len(cells) * instances, "inlier swap", unit="instances", enabled=progress)
    rows = []
    for grid, cfg in cells:
        gen = {k: v for k, v in cfg.items() if k != "focal_px"}
        label = cell_label(dict(cfg, grid=grid))
        for k in range(instances):
            inst = make_instance(k, focal_px=cfg["focal_px"], **gen)
            for r in run_instance(inst, cfg["focal_px"], ours_px, poselib_px, ours, pl):
                rows.append(dict(r, grid=grid, cell=label, instance=k))
            bar.update(1, label)
    return rows


def _med(v):
    v = [x for x in v if math.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def markdown(rows, ours_px: float, poselib_px: float) -> str:
    """Per cell: each inlier set (size, recall, outliers in) and the errors of the full pipeline
    that chose it and of both LS refinements on it; the paired rotation comparison of ours LS."""
    out = [f"Inlier sets: ours at {ours_px:g} px (`auto+ransac`), PoseLib at {poselib_px:g} px. "
           "'full' = the pipeline that chose the set; 'ours LS' / 'PoseLib LS' = that refinement on the set.", "",
           "| cell | inlier set | n med | true-inlier recall med | outliers in med | refit | rot med [deg] "
           "| t-dir med [deg] | AUC@5 |", "|" + "---|" * 9]
    for cell in dict.fromkeys(r["cell"] for r in rows):
        for s in SETS:
            sel = [r for r in rows if r["cell"] == cell and r["set"] == s]
            for v in VARIANTS:
                vs = [r for r in sel if r["variant"] == v]
                auc5 = pose_auc([r["pose"] for r in vs])[0]
                out.append(f"| {cell} | {s} | {_med([r['n'] for r in vs]):.0f} | {_med([r['recall'] for r in vs]):.2f} "
                           f"| {_med([r['outliers_in'] for r in vs]):.0f} | {v} | {_med([r['rot'] for r in vs]):.3f} "
                           f"| {_med([r['tdir'] for r in vs]):.3g} | {100 * auc5:.1f} |")
    out += ["", "Same refinement (ours LS) on our set vs on PoseLib's, paired per instance:", "",
            "| cell | our set | rot med on ours / on PoseLib's [deg] | median paired difference [deg] "
            "| ours lower in |", "|---|---|---|---|---|"]
    for cell in dict.fromkeys(r["cell"] for r in rows):
        for s in SETS[:-1]:
            out.append(_paired_line(rows, cell, s))
    return "\n".join(out) + "\n"


def _paired_line(rows, cell, ours_set):
    def rot(s):
        return {r["instance"]: r["rot"] for r in rows
                if r["cell"] == cell and r["set"] == s and r["variant"] == "ours LS"}

    a, b = rot(ours_set), rot("poselib")
    keys = [k for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    d = [a[k] - b[k] for k in keys]
    return (f"| {cell} | {ours_set} | {_med(a.values()):.3f} / {_med(b.values()):.3f} | {_med(d):+.4f} "
            f"| {sum(x < 0 for x in d)}/{len(keys)} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m relpose_ros.bench.inlier_swap", description=__doc__.split("\n")[0])
    ap.add_argument("--grids", nargs="*", default=[], help="accuracy grids (default: all)")
    ap.add_argument("--instances", type=int, default=40)
    ap.add_argument("--ours-px", type=float, default=1.0, help="our threshold [px]")
    ap.add_argument("--poselib-px", type=float, default=1.0, help="PoseLib's threshold [px]")
    ap.add_argument("--out", default=None, help="write the Markdown tables here (else stdout)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    rows = run(args.grids, args.instances, args.ours_px, args.poselib_px, not args.no_progress)
    md = markdown(rows, args.ours_px, args.poselib_px)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(md)
    else:
        print(md, end="")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
