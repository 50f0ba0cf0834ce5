"""How well do confidence regions of the translation direction cover the truth at small baselines?
Wald (the Gauss-Newton covariance) against likelihood-ratio regions, at a known noise level.

    .venv/bin/python experiments/direction_regions.py --T 0.015 --instances 150   # and --T 0.05

Per seed (N 100 outlier-free, sigma 1 px at f 800 px, FOV 60 deg, depth 1-4 m): the least-squares
Sampson optimum on all pairs (refined from the truth and from the full pipeline's pose, the lower
kept), then with sigma = 1 px / f known: the joint likelihood-ratio statistic at the truth
(C(R_gt, t_gt) - C_min) / sigma^2 against chi2_5, the profile one (R re-optimized at t_gt) against
chi2_2, and the Wald statistic of the direction error under the Gauss-Newton covariance against
chi2_2. Printed: the fractions inside the 68.27 / 95.45 / 99.73 % quantiles (calibrated: those
fractions), the median direction error and the median 1-sigma direction angle of the covariance.
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import chi2

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import exp_so3, tangent_basis
from relpose_ros.local.covariance import sampson_covariance, tangent_covariance
from relpose_ros.local.sampson import refine_best, residuals, residuals_and_jacobian

FOCAL = 800.0
LEVELS = (0.6827, 0.9545, 0.9973)


def cost(f1, f2, R, t) -> float:
    e = residuals(f1, f2, R, t)
    return float(e @ e)


def profile(f1, f2, R, t, iters: int = 30) -> float:
    """min over R of the least-squares Sampson cost at fixed t (Gauss-Newton on the rotation)."""
    f = cost(f1, f2, R, t)
    for _ in range(iters):
        e, J = residuals_and_jacobian(f1, f2, R, t)
        R2 = exp_so3(-np.linalg.solve(J[:, :3].T @ J[:, :3], J[:, :3].T @ e)) @ R
        f2_ = cost(f1, f2, R2, t)
        if not f2_ < f:
            break
        R, f = R2, f2_
    return f


def statistics(seed: int, T: float) -> tuple[float, float, float, float, float]:
    """(joint LR, profile LR, Wald, direction error deg, covariance 1-sigma deg) of one seed."""
    inst = make_instance(seed, num_points=100, sigma_px=1.0, fov_deg=60, translation=T, min_depth=1, max_depth=4,
                         focal_px=FOCAL)
    f1, f2, sigma = inst.f1, inst.f2, 1.0 / FOCAL
    res = solve_relative_pose(f1, f2, robust="ransac", focal_px=FOCAL)
    starts = [(inst.R, inst.t)] + ([(res.R, res.t)] if res.R is not None else [])
    fit = refine_best(f1, f2, starts, 1.0, None, "squared", "angular", 100)
    c_min = cost(f1, f2, fit.R, fit.t)
    t_gt = inst.t if inst.t @ fit.t > 0 else -inst.t
    joint = (cost(f1, f2, inst.R, t_gt) - c_min) / sigma**2
    prof = (profile(f1, f2, inst.R, t_gt) - c_min) / sigma**2
    S = tangent_covariance(sampson_covariance(f1, f2, fit.R, fit.t, None, None, "squared"), fit.t)[3:, 3:]
    S *= sigma**2 / (c_min / (len(f1) - 5))  # the covariance at the known sigma
    tau = tangent_basis(fit.t).T @ t_gt
    wald = float(tau @ np.linalg.solve(S, tau))
    err = float(np.degrees(np.arccos(np.clip(abs(t_gt @ fit.t), -1.0, 1.0))))
    return joint, prof, wald, err, float(np.degrees(np.sqrt(np.linalg.eigvalsh(S)[-1])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--T", type=float, default=0.015, help="baseline in metres")
    ap.add_argument("--instances", type=int, default=150)
    args = ap.parse_args(argv)
    r = np.array([statistics(s, args.T) for s in range(args.instances)])
    print(f"T = {args.T} m, {args.instances} seeds; fraction inside the 1/2/3-sigma quantiles [%]:")
    for name, col, dof in (("joint likelihood ratio (5 dof)", 0, 5), ("profile likelihood ratio, direction", 1, 2),
                           ("Wald (Gauss-Newton covariance), direction", 2, 2)):
        print(f"  {name:42s} " + " / ".join(f"{100 * np.mean(r[:, col] <= chi2.ppf(p, dof)):.0f}" for p in LEVELS))
    print(f"  median direction error {np.median(r[:, 3]):.2f} deg, "
          f"median covariance 1-sigma {np.median(r[:, 4]):.2f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
