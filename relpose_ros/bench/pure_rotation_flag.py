"""Pure-rotation flag rates at small N (the cap on the F threshold in degeneracy/pure_rotation.py).

    relpose_bench pure-rotation [--instances 60]

Prints, per setting, the fraction of instances that solve_relative_pose(method="fast") labels
"pure_rotation", and how many it certifies: true pure rotations (|t| = 0.5 mm at 3.5-4.5 m) should be
flagged (a certified one carries a meaningless t), generic motions (the seed's default and
sigma = 2 px, N = 8, FOV 60) should not.
"""
import argparse

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.progress import progress

PURE = dict(translation=0.0005, min_depth=3.5, max_depth=4.5)
SETTINGS = {"pure rotation, N=10": dict(num_points=10, **PURE),
            "pure rotation, N=30": dict(num_points=30, **PURE),
            "pure rotation, N=8, 2 px, FOV 60": dict(sigma_px=2.0, num_points=8, fov_deg=60, **PURE),
            "generic: seed default (N=10)": {},
            "generic: 2 px, N=8, FOV 60": dict(sigma_px=2.0, num_points=8, fov_deg=60)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench pure-rotation", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=60)
    ap.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    args = ap.parse_args(argv)
    k = args.instances
    if k < 1:
        raise ValueError(f"--instances must be >= 1, got {k}")
    for name, cfg in SETTINGS.items():
        res = [solve_relative_pose(i.f1, i.f2, method="fast")
               for i in (make_instance(s, **cfg) for s in progress(range(k), label=name, enabled=args.progress))]
        flagged = sum(r.status == "pure_rotation" for r in res)
        cert = sum(r.certified for r in res)
        print(f"{name:36s} flagged pure_rotation {flagged}/{k} ({100 * flagged / k:.1f}%); "
              f"certified (with a translation) {cert}/{k} ({100 * cert / k:.1f}%)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
