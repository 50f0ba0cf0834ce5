"""How well the covariance published with an unrefined pose (refine=None: the certified algebraic
optimum) covers the truth, against the pose's own error.

    .venv/bin/python experiments/unrefined_coverage.py --instances 40

Per cell (T 1.5 cm, 5 cm, 20 cm, 1 m; N 100, sigma 1 px at f 800 px, FOV 60 deg, depth 1-4 m, no
outliers), solve_relative_pose(robust="ransac", focal_px=800, threshold_px=1, refine=None) and the
covariance the node publishes for it (ros/pose_covariance.py: the epipolar cost's Gauss-Newton
estimate on the inliers), and for comparison the HC3 sandwich of the same least-squares problem
(heteroscedastic algebraic residuals). Printed: the rotation / direction error medians next to
the medians of the covariance's 1-sigma angles, and the fractions of instances inside the
1 / 2 / 3-sigma regions (rotation 3 dof | direction 2 dof), pure_rotation / ambiguous left out.
"""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.bench.coverage import FOCAL, coverage, mahalanobis
from relpose_ros.bench.metrics import direction_error_deg, rotation_error_deg
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.covariance import (UNOBSERVABLE_VARIANCE, _embed, direction_sigma_deg, epipolar_jacobian,
                                          leverages, safe_covariance)
from relpose_ros.ros.pose_covariance import pose_covariance


def hc3(f1, f2, R, t) -> np.ndarray:
    """HC3 sandwich covariance of least squares on the algebraic residuals t . (f1 x R f2)."""
    r, J = epipolar_jacobian(f1, f2, R, t)
    A = J.T @ J
    A_inv = safe_covariance(A, 1.0)
    h = np.clip(leverages(J, np.ones(len(r)), A), 0.0, 0.99)
    return _embed(A_inv @ (J.T @ (((r / (1.0 - h)) ** 2)[:, None] * J)) @ A_inv, t, UNOBSERVABLE_VARIANCE)


def cell(T: float, instances: int) -> str:
    m = {"published (epipolar GN)": ([], []), "HC3 sandwich": ([], [])}
    err, sig, skipped = [], [], 0
    for s in range(instances):
        inst = make_instance(s, num_points=100, sigma_px=1.0, fov_deg=60, translation=T, min_depth=1, max_depth=4,
                             focal_px=FOCAL)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=FOCAL, threshold_px=1.0, refine=None)
        if res.R is None or res.status in ("pure_rotation", "ambiguous"):
            skipped += 1
            continue
        cov = pose_covariance(res, inst.f1, inst.f2)
        err.append((rotation_error_deg(res.R, inst.R), direction_error_deg(res.t, inst.t)))
        sig.append((np.degrees(np.sqrt(np.linalg.eigvalsh(cov[3:, 3:])[-1])), direction_sigma_deg(cov, res.t)))
        sel = res.inliers
        for name, c in (("published (epipolar GN)", cov), ("HC3 sandwich", hc3(inst.f1[sel], inst.f2[sel], res.R,
                                                                                res.t))):
            r, d = mahalanobis(c, res.R, res.t, inst.R, inst.t)
            m[name][0].append(r)
            m[name][1].append(d)
    e, g = np.median(err, axis=0), np.median(sig, axis=0)
    out = [f"T {T} m, {instances - skipped} of {instances} (rest pure_rotation / ambiguous): error median rotation "
           f"{e[0]:.3f} deg (1-sigma {g[0]:.3f}), direction {e[1]:.2f} deg (1-sigma {g[1]:.2f})"]
    for name, (mr, md) in m.items():
        out.append(f"  {name:24s} " + "/".join(f"{100 * x:.0f}" for x in coverage(mr, 3)) + " | "
                   + "/".join(f"{100 * x:.0f}" for x in coverage(md, 2)))
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=40)
    args = ap.parse_args(argv)
    for T in (0.015, 0.05, 0.2, 1.0):
        print(cell(T, args.instances), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
