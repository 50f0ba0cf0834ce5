"""Why the published covariance missed the truth at a narrow field of view: the model or the covariance?

    .venv/bin/python experiments/narrow_fov_coverage_diagnosis.py [--fov 20] [--instances 200] [--show 12]

The narrow-FOV accuracy cell (bench/sweeps.py: FOV --fov at f 1500 px, N 100, sigma 1 px, T 0.2 m,
outlier-free), the default robust solve. Per instance, against the ground truth:
- the likelihood-ratio statistic of the truth, (cost(truth) - cost(LS min)) / sigma^2, with the
  least-squares Sampson cost on all pairs (sigma^2 = cost(LS min) / (N - 5)): chi-square with 5 dof
  if the cost models the noise (then the regions of a correct covariance can hold the truth);
- the squared Mahalanobis distance of the rotation error under the published covariance (as the node
  publishes it, ros/pose_covariance.py) and under
  the least-squares Gauss-Newton covariance at the LS minimum;
- the standard deviation of each along the error's direction, and the support size.
Printed: the instances with the largest published distance, the LR quantiles against chi-square(5),
and how many instances lie beyond the 3-sigma region (3 dof) under each covariance.
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.stats

from relpose_ros import single_threaded_blas
from relpose_ros.bench.coverage import SKIPPED, mahalanobis
from relpose_ros.bench.sweeps import accuracy_cells
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import log_so3, rotation_angle_deg
from relpose_ros.local.covariance import sampson_covariance
from relpose_ros.local.sampson import refine, residuals
from relpose_ros.ros.pose_covariance import pose_covariance



def _std_along(cov: np.ndarray, d: np.ndarray) -> float:
    u = d / max(np.linalg.norm(d), 1e-300)
    return float(np.degrees(np.sqrt(u @ cov[3:, 3:] @ u)))


def diagnose(seed: int, setting: dict) -> dict | None:
    inst = make_instance(seed, **setting)
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=setting["focal_px"], threshold_px=1.0)
    if res.R is None or res.status in SKIPPED:  # as the coverage bench
        return None
    t_gt = inst.t / np.linalg.norm(inst.t)
    R_ls, t_ls, c_ls, _, _ = refine(inst.f1, inst.f2, res.R, res.t, 1.0, None, "squared")
    c_gt = float(np.sum(residuals(inst.f1, inst.f2, inst.R, t_gt) ** 2))
    cov_ls = sampson_covariance(inst.f1, inst.f2, R_ls, t_ls, None, None, "squared")
    cov = pose_covariance(res, inst.f1, inst.f2)  # as the node publishes it
    d = log_so3(inst.R @ res.R.T)
    return {"seed": seed, "m2_published": mahalanobis(cov, res.R, res.t, inst.R, inst.t)[0],
            "m2_ls": mahalanobis(cov_ls, R_ls, t_ls, inst.R, inst.t)[0], "error_deg": rotation_angle_deg(inst.R, res.R),
            "published_to_ls_deg": rotation_angle_deg(R_ls, res.R), "lr": (c_gt - c_ls) / (c_ls / (len(inst.f1) - 5)),
            "std_published_deg": _std_along(cov, d), "std_ls_deg": _std_along(cov_ls, d),
            "support": res.info.get("refinement_support")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fov", type=float, default=20.0)
    ap.add_argument("--instances", type=int, default=200)
    ap.add_argument("--show", type=int, default=12)
    args = ap.parse_args(argv)
    single_threaded_blas()
    (_, setting), = [c for c in accuracy_cells(["narrow_fov"])
                     if c[1]["fov_deg"] == args.fov and c[1]["outlier_ratio"] == 0.0]
    rows = [r for r in (diagnose(s, setting) for s in range(args.instances)) if r is not None]
    rows.sort(key=lambda r: -r["m2_published"])
    keys = ["seed", "m2_published", "m2_ls", "error_deg", "published_to_ls_deg", "lr", "std_published_deg",
            "std_ls_deg", "support"]
    print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
    for r in rows[:args.show]:
        print("| " + " | ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    q3 = scipy.stats.chi2.ppf(0.9973, 3)
    lr = np.array([r["lr"] for r in rows])
    print(f"\n{len(rows)} instances; beyond the rotation 3-sigma region: published "
          f"{sum(r['m2_published'] > q3 for r in rows)}, least squares {sum(r['m2_ls'] > q3 for r in rows)}")
    print("LR statistic of the truth, 50 / 90 / 99 % quantiles:", np.percentile(lr, [50, 90, 99]).round(1),
          "chi-square(5):", scipy.stats.chi2.ppf([0.5, 0.9, 0.99], 5).round(1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
