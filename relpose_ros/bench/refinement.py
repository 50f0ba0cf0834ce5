"""The refinement stage inside solve_relative_pose: the certified optimum (res.R_certified) and the
published refined pose (res.R) of one robust="ransac" solve with focal_px / threshold_px, against
PoseLib's estimate_relative_pose on the same inputs with the same pixel threshold, on relpose_bench's
accuracy grids; and the choice of the Sampson metric (angular vs image plane) under pixel noise.

    .venv/bin/python -m relpose_ros.bench.refinement --instances 40 --plot docs/accuracy_refined.png
    .venv/bin/python -m relpose_ros.bench.refinement --metric-check --instances 100
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from relpose_ros.bench.methods import make_poselib
from relpose_ros.bench.metrics import direction_error_deg, pose_auc, rotation_error_deg
from relpose_ros.bench.sweeps import Progress, accuracy_cells, cell_label
from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.sampson import refine_best
from relpose_ros.core import solve_relative_pose


def _errs(R, t, inst):
    return rotation_error_deg(R, inst.R), direction_error_deg(t, inst.t)


def run_grid(instances: int, threshold_px: float = 1.0):
    pl = make_poselib()
    cells = accuracy_cells([])
    rows = []
    bar = Progress(len(cells) * instances, "refinement")
    for grid, cfg in cells:
        gen = {k: v for k, v in cfg.items() if k != "focal_px"}
        for s in range(instances):
            inst = make_instance(s, focal_px=cfg["focal_px"], **gen)
            t0 = time.perf_counter()
            res = solve_relative_pose(inst.f1, inst.f2, "auto", robust="ransac", focal_px=cfg["focal_px"],
                                      threshold_px=threshold_px)
            dt = time.perf_counter() - t0
            R_c, t_c = res.R_certified, res.t_certified
            if res.status == "pure_rotation" or R_c is None:
                R_c, t_c = res.R, res.t
            out = pl.run(inst.f1, inst.f2, None, {"focal_px": cfg["focal_px"], "threshold_px": threshold_px})
            label = cell_label(dict(cfg, grid=grid))
            for name, R, t, ms in (("certified (auto+ransac)", R_c, t_c, dt * 1e3),
                                   ("refined (published)", res.R, res.t, dt * 1e3),
                                   ("poselib", out.R, out.t, out.time_s * 1e3)):
                er, et = _errs(R, t, inst)
                rows.append({"cell": label, "method": name, "rot": er, "tdir": et, "ms": ms,
                             "pure": res.status == "pure_rotation" and name != "poselib"})
            bar.update(1, label)
    return rows


def table(rows):
    print("| cell | method | rot med [deg] | t-dir med [deg] | AUC@5 / 10 / 20 [%] | pure_rotation % | time med [ms] |")
    print("|---|---|---|---|---|---|---|")
    for cell in dict.fromkeys(r["cell"] for r in rows):
        for m in dict.fromkeys(r["method"] for r in rows):
            sel = [r for r in rows if r["cell"] == cell and r["method"] == m]
            auc = pose_auc([max(r["rot"], r["tdir"]) for r in sel])
            rot, tdir = np.median([r["rot"] for r in sel]), np.median([r["tdir"] for r in sel])
            print(f"| {cell} | {m} | {rot:.3f} | {tdir:.2f} "
                  f"| {' / '.join(f'{100 * a:.1f}' for a in auc)} | {100 * np.mean([r['pure'] for r in sel]):.0f} "
                  f"| {np.median([r['ms'] for r in sel]):.1f} |")


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = list(dict.fromkeys(r["cell"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig, axes = plt.subplots(3, 1, figsize=(13, 9), sharex=True)
    w = 0.8 / len(methods)
    for j, m in enumerate(methods):
        x = np.arange(len(cells)) + (j - (len(methods) - 1) / 2) * w
        sel = [[r for r in rows if r["cell"] == c and r["method"] == m] for c in cells]
        axes[0].bar(x, [np.median([r["rot"] for r in s]) for s in sel], w, label=m)
        axes[1].bar(x, [np.median([r["tdir"] for r in s]) for s in sel], w)
        axes[2].bar(x, [100 * pose_auc([max(r["rot"], r["tdir"]) for r in s])[0] for s in sel], w)
    axes[0].set_ylabel("rot. err. median [deg]")
    axes[1].set_ylabel("t-dir. err. median [deg]")
    axes[1].set_yscale("log")
    axes[2].set_ylabel("pose AUC@5 [%]")
    axes[2].set_xticks(range(len(cells)))
    axes[2].set_xticklabels(cells, rotation=30, ha="right", fontsize=8)
    axes[0].legend(fontsize=8)
    axes[0].set_title("same inputs, 1 px threshold for both; refined = published pose of solve_relative_pose",
                      fontsize=9)
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=72)


def image_plane_noise(inst, sigma_px, focal_px, rng):
    """Bearings of the noise-free instance with Gaussian noise on the image-plane point f / f_z."""
    out = []
    for f in (inst.f1, inst.f2):
        x = f[:, :2] / f[:, 2:] + rng.normal(scale=sigma_px / focal_px, size=(len(f), 2))
        g = np.hstack([x, np.ones((len(f), 1))])
        out.append(g / np.linalg.norm(g, axis=1, keepdims=True))
    return out


def metric_check(instances: int):
    """Angular vs pinhole Sampson metric under image-plane noise (what a pinhole camera produces)."""
    print("| FOV [deg] | metric | rot med [deg] | t-dir med [deg] |")
    print("|---|---|---|---|")
    for fov in (40.0, 60.0, 90.0, 120.0):
        res = {m: [] for m in ("angular", "pinhole")}
        for s in range(instances):
            inst = make_instance(s, num_points=100, sigma_px=0.0, fov_deg=fov, translation=0.5, max_depth=4)
            f1, f2 = image_plane_noise(inst, 1.0, 800.0, np.random.default_rng(s))
            for m in res:
                fit = refine_best(f1, f2, [(inst.R, inst.t)], 1.0 / 800.0, kind="squared", metric=m)
                res[m].append(_errs(fit.R, fit.t, inst))
        for m, v in res.items():
            v = np.asarray(v)
            print(f"| {fov:g} | {m} | {np.median(v[:, 0]):.4f} | {np.median(v[:, 1]):.3f} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--instances", type=int, default=40)
    p.add_argument("--plot", default=None)
    p.add_argument("--metric-check", action="store_true")
    a = p.parse_args(argv)
    if a.metric_check:
        metric_check(a.instances)
        return 0
    rows = run_grid(a.instances)
    table(rows)
    if a.plot:
        plot(rows, a.plot)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
