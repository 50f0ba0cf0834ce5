"""How closely the compiled robust path reproduces its numpy oracle (test/robust_oracle.py).

    .venv/bin/python experiments/robust_oracle_agreement.py [--bags BAG ...] [--focal-px 517]

1. 5-point roots: for seeded samples (60 per instance, 3 instances, noise-free and sigma 1 px with
   30% outliers), the share of roots equal to the oracle's to 1e-9 and the essential-constraint
   residual |2 E E^T E - tr(E E^T) E|_max + |det E| of both (median, worst).
2. With --bags: every pair solved by solve_relative_pose(robust="ransac", focal_px) with the
   kernels, then with the oracle's scoring / Sampson functions swapped in, then with the oracle's
   5-point solver swapped in: pairs whose published (R, t) differs by more than 1e-9, and for pairs
   whose inliers differ the t-direction error against ground truth of both runs.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "test"))

import robust_oracle as oracle  # noqa: E402
from relpose_ros import single_threaded_blas  # noqa: E402
from relpose_ros.compiled import rotation as compiled_rotation  # noqa: E402
from relpose_ros.core import solve_relative_pose  # noqa: E402
from relpose_ros.data.synthetic import make_instance  # noqa: E402
from relpose_ros.geometry.so3 import direction_angle_deg  # noqa: E402
from relpose_ros.local import covariance, refinement, sampson  # noqa: E402
from relpose_ros.robust import consensus, ransac, support  # noqa: E402
from relpose_ros.robust.consensus import draw_samples  # noqa: E402
from relpose_ros.robust.five_point import five_point_batch  # noqa: E402


def _constraint(E):
    return np.abs(2 * E @ E.T @ E - np.trace(E @ E.T) * E).max() + abs(np.linalg.det(E))


def roots(cfg: dict, label: str) -> None:
    close = total = 0
    ours, theirs = [], []
    for seed in range(3):
        inst = make_instance(seed, 80, **cfg)
        idx = draw_samples(np.random.default_rng(seed), 80, 60, 5)
        Es, v = five_point_batch(inst.f1[idx], inst.f2[idx])
        Eo, vo = oracle.five_point_batch(inst.f1[idx], inst.f2[idx])
        for b in range(len(idx)):
            A, B = Es[b][v[b]], Eo[b][vo[b]]
            if len(A) != len(B) or not len(A):
                continue
            d = np.abs(A[:, None] - B[None]).max(axis=(2, 3))
            for i, j in enumerate(d.argmin(axis=1)):
                total += 1
                close += d[i, j] <= 1e-9
                ours.append(_constraint(A[i]))
                theirs.append(_constraint(B[j]))
    print(f"| {label} | {close}/{total} | {np.median(ours):.2g} / {max(ours):.2g} | "
          f"{np.median(theirs):.2g} / {max(theirs):.2g} |")


def _swap(which: str) -> None:
    if which == "five_point":
        ransac.five_point_batch = oracle.five_point_batch
        return
    ransac.msac_scores = oracle.msac_scores
    for module in (ransac, consensus):
        module.sampson_angular = oracle.sampson_angular
    support.permuted_inliers, compiled_rotation.msac_batch = oracle.permuted_inliers, oracle.rotation_msac_batch
    sampson.refine, sampson.residuals, refinement.residuals = oracle.refine, oracle.residuals, oracle.residuals
    covariance.residuals_and_jacobian, covariance.loss = oracle.residuals_and_jacobian, oracle.loss


def real_pairs(bags, focal: float) -> None:
    from relpose_ros.data.bags import read_matches_bag

    frames = [f for bag in bags for f in read_matches_bag(bag)]

    def solve_all():
        return [solve_relative_pose(f.f1, f.f2, robust="ransac", focal_px=focal) for f in frames]

    ref = solve_all()
    for which in ("scoring and Sampson", "five_point"):
        _swap(which)  # cumulative: the second row has every oracle function in
        out = solve_all()
        diff = [(np.abs(a.R - b.R).max(), np.abs(a.t - b.t).max(), int((a.inliers != b.inliers).sum()))
                for a, b in zip(ref, out)]
        bad = [d for d in diff if max(d[:2]) > 1e-9]
        worst = max((d[1] for d in bad), default=0.0)
        other = [k for k, d in enumerate(diff) if d[2] > 0]
        gt = "; ".join(f"pair {k}: t-direction error {direction_angle_deg(ref[k].t, frames[k].t):.1f} vs "
                       f"{direction_angle_deg(out[k].t, frames[k].t):.1f} deg" for k in other)
        print(f"| oracle {which} swapped in | {len(bad)}/{len(frames)} | "
              f"{len(other)} | {worst:.2g} | {gt or '-'} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bags", nargs="*", default=[])
    p.add_argument("--focal-px", type=float, default=517.0)
    args = p.parse_args(argv)
    single_threaded_blas()
    print("| 5-point samples | roots equal to 1e-9 | constraint residual ours: median / worst | oracle |")
    print("|---|---|---|---|")
    roots({"sigma_px": 0.0}, "noise-free")
    roots({"sigma_px": 1.0, "outlier_ratio": 0.3}, "sigma 1 px, 30% outliers")
    if args.bags:
        print("\n| fr1_xyz pairs, robust='ransac' | pairs with (R, t) differing > 1e-9 | of them with other "
              "inliers | largest t difference | ground truth: kernels vs oracle |")
        print("|---|---|---|---|---|")
        real_pairs(args.bags, args.focal_px)
    return 0


if __name__ == "__main__":
    sys.exit(main())
