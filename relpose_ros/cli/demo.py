"""`relpose_demo`: solve one seeded synthetic instance (the seed's §6.1 default) with each method."""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.core import METHODS, solve_relative_pose, verify_certificate
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.data.synthetic import make_instance


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--sigma", type=float, default=0.5, help="pixel noise at f = 800 px")
    args = ap.parse_args(argv)
    inst = make_instance(seed=args.seed, num_points=args.points, sigma_px=args.sigma)
    np.set_printoptions(precision=6, suppress=True)
    print(f"ground truth: R=\n{inst.R}\nt={inst.t}  (baseline {inst.baseline:.3f} m)")
    for m in METHODS:
        r = solve_relative_pose(inst.f1, inst.f2, method=m)
        lb = "-" if r.lower_bound is None else f"{r.lower_bound:.6e}"
        gap = "-" if r.gap is None else f"{r.gap:.2e}"
        check = "" if r.certificate is None else f" verify={verify_certificate(inst.f1, inst.f2, r):.6e}"
        print(f"\n[{m}] path={r.method} status={r.status} certified={r.certified} time={1e3 * r.solve_time_s:.1f} ms")
        print(f"  R=\n{r.R}\n  t={r.t}\n  cost={r.cost:.6e} lower_bound={lb} gap={gap}{check}")
        print(f"  rotation error {rotation_angle_deg(r.R, inst.R):.4f} deg, "
              f"translation error {direction_angle_deg(r.t, inst.t):.3f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
