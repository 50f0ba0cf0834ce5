"""Labels and errors of the default robust solve at fields of view narrower than the accuracy grid's.

    .venv/bin/python experiments/very_narrow_fov_labels.py [--instances 100] [--fovs 10 15 20] [--n 30 50 100] \
        [--diagnose]

Outlier-free scenes (every pair a true match), sigma 1 px at f 1500 px, T 0.2 m, depth 1-4 m, the
default robust solve with focal_px 1500 and threshold_px 1 (the accuracy grid's narrow-FOV cells are
FOV 20-40 deg at N 100). Per FOV x N: the status counts and, for the certified results, the
rotation error against the truth (median, 90th percentile, max, degrees), how many are more than
1 deg off and how many of those lie beyond the published covariance's rotation 3-sigma region.
--diagnose: for those beyond 3 sigma, which failure it is: the least-squares Sampson minimum reached
from the truth is the published pose's basin (one basin; the truth's likelihood-ratio statistic
against it, chi-square(5) if the cost models the noise) or another basin (its cost against the
published basin's, in sigma^2; negative: the published pose is not the cost's global minimum);
and for each no_consensus result the certified optimum's rotation error and the size of the
search's epipolar consensus.
"""
from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import scipy.stats

from relpose_ros import single_threaded_blas
from relpose_ros.bench.coverage import mahalanobis
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.local.sampson import refine, residuals
from relpose_ros.ros.pose_covariance import pose_covariance

FOCAL = 1500.0



def basins(inst, res) -> str:
    """One line: the failure of a certified pose beyond its 3-sigma region (module docstring)."""
    t_gt = inst.t / np.linalg.norm(inst.t)
    R_m, _, c_m, _, _ = refine(inst.f1, inst.f2, res.R, res.t, 1.0, None, "squared")
    R_g, _, c_g, _, _ = refine(inst.f1, inst.f2, inst.R, t_gt, 1.0, None, "squared")
    s2 = c_m / (len(inst.f1) - 5)
    if rotation_angle_deg(R_g, R_m) < 0.5:
        lr = (float(np.sum(residuals(inst.f1, inst.f2, inst.R, t_gt) ** 2)) - c_m) / s2
        return f"one basin, truth's LR {lr:.1f}"
    return f"another basin {rotation_angle_deg(R_g, R_m):.1f} deg away, its cost {(c_g - c_m) / s2:+.1f} sigma^2"


def cell(fov: float, n: int, instances: int, diagnose: bool = False) -> str:
    q3 = scipy.stats.chi2.ppf(0.9973, 3)
    status, errs, far, beyond, notes = Counter(), [], 0, 0, []
    for s in range(instances):
        inst = make_instance(s, num_points=n, sigma_px=1.0, fov_deg=fov, translation=0.2, min_depth=1.0,
                             max_depth=4.0, focal_px=FOCAL)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=FOCAL, threshold_px=1.0)
        status[res.status] += 1
        if diagnose and res.status == "no_consensus":
            off = rotation_angle_deg(inst.R, res.R)
            notes.append(f"  seed {s}: no_consensus, the certified optimum {off:.1f} deg off, "
                         f"the search's consensus {res.info.get('epipolar_consensus')}/{n}")
        if res.status != "certified":
            continue
        err = rotation_angle_deg(inst.R, res.R)
        errs.append(err)
        if err > 1.0:
            far += 1
            out = mahalanobis(pose_covariance(res, inst.f1, inst.f2), res.R, res.t, inst.R, inst.t)[0] > q3
            beyond += out
            if out and diagnose:
                notes.append(f"  seed {s}: {err:.1f} deg off, {basins(inst, res)}")
    e = np.asarray(errs) if errs else np.full(1, np.nan)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(status.items()))
    return (f"| {fov:g}° | {n} | {counts} | {np.median(e):.2f} / {np.percentile(e, 90):.2f} / {e.max():.1f} "
            f"| {far} ({beyond}) |" + "".join("\n" + x for x in notes))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--fovs", type=float, nargs="+", default=[10.0, 15.0, 20.0])
    ap.add_argument("--n", type=int, nargs="+", default=[30, 50, 100])
    ap.add_argument("--diagnose", action="store_true")
    args = ap.parse_args(argv)
    single_threaded_blas()
    print("| FOV | N | status | certified: rotation error median / p90 / max [deg] "
          "| certified > 1° off (beyond the rotation 3σ) |\n|---|---|---|---|---|")
    for fov in args.fovs:
        for n in args.n:
            print(cell(fov, n, args.instances, args.diagnose), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
