"""relpose_synth_bag OUT_BAG: synthetic matches along a handheld-like trajectory, with ground truth."""
from __future__ import annotations

import argparse
import sys

from relpose_ros.data.bags import STORAGES, check_output_bag, write_matches_bag
from relpose_ros.data.trajectories import synth_frames
from relpose_ros.cli.common import finite_float, int_at_least, run


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="relpose_synth_bag", description=__doc__)
    p.add_argument("out_bag", help="output bag folder (must not exist unless --force)")
    p.add_argument("--pairs", type=int_at_least(1), default=20, help="number of /matches messages (default 20)")
    p.add_argument("--points", type=int_at_least(1), default=100, help="correspondences per pair (default 100)")
    p.add_argument("--sigma", type=finite_float(0.0), default=0.5,
                   help="pixel noise at f = 800 px, >= 0 (default 0.5)")
    p.add_argument("--step", type=int_at_least(1), default=1, help="pair frame i with i+STEP (default 1)")
    p.add_argument("--rate-hz", type=finite_float(0.0, strict=True), default=5.0,
                   help="frame rate of the trajectory (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--storage", choices=tuple(STORAGES), default="mcap")
    p.add_argument("--frame-id", default="camera_optical")
    p.add_argument("--force", action="store_true", help="replace an existing bag folder")
    return p


def _main(argv) -> int:
    a = parser().parse_args(argv)
    check_output_bag(a.out_bag, a.force)
    frames = synth_frames(a.pairs, a.points, a.sigma, a.step, a.rate_hz, a.seed, frame_id=a.frame_id)
    write_matches_bag(a.out_bag, frames, a.storage, overwrite=a.force)
    print(f"wrote {a.out_bag}: {len(frames)} pairs x {a.points} points, sigma {a.sigma} px")
    return 0


def main(argv=None) -> int:
    return run("relpose_synth_bag", _main, argv)


if __name__ == "__main__":
    sys.exit(main())
