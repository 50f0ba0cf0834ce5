"""relpose_record_tum SEQ_DIR OUT_BAG: TUM RGB-D images -> matched bearings + ground truth bag."""
from __future__ import annotations

import argparse
import sys

from relpose_ros.data import tum
from relpose_ros.data.bags import STORAGES, check_output_bag, write_matches_bag
from relpose_ros.data.features import DETECTORS, WEIGHTINGS
from relpose_ros.cli.common import CliError, run
from msg_adapters.pointcloud import FLOAT32, FLOAT64


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="relpose_record_tum", description=__doc__)
    p.add_argument("seq_dir", help="TUM sequence folder (rgb.txt, groundtruth.txt, rgb/)")
    p.add_argument("out_bag", help="output bag folder (must not exist unless --force)")
    p.add_argument("--force", action="store_true", help="replace an existing bag folder")
    p.add_argument("--step", type=int, default=5, help="pair frame i with i+STEP (default 5)")
    p.add_argument("--stride", type=int, default=1, help="first frames i = 0, STRIDE, ... (default 1)")
    p.add_argument("--max-pairs", type=int, default=None, help="record at most this many pairs")
    p.add_argument("--detector", choices=DETECTORS, default="sift")
    p.add_argument("--max-features", type=int, default=2000)
    p.add_argument("--ratio", type=float, default=0.8, help="Lowe ratio (default 0.8)")
    p.add_argument("--gt-filter", type=float, default=None, metavar="DEG",
                   help="drop matches whose angular epipolar error w.r.t. ground truth exceeds DEG "
                        "degrees (max over both views; 1 px ~ 0.11 deg for freiburg cameras)")
    p.add_argument("--weights", choices=WEIGHTINGS, default="none",
                   help="per-match weight field: none (default) or scale (1 / (s1^2 + s2^2) from the two "
                        "keypoint sizes, median 1: inverse variance of the keypoint positions)")
    p.add_argument("--camera", default=None, help="freiburg1|freiburg2|freiburg3 (default: from folder name)")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"))
    p.add_argument("--distortion", type=float, nargs=5, metavar=("K1", "K2", "P1", "P2", "K3"))
    p.add_argument("--storage", choices=tuple(STORAGES), default="mcap")
    p.add_argument("--float32", action="store_true", help="FLOAT32 fields (default FLOAT64)")
    p.add_argument("--frame-id", default="camera_optical", help="camera-1 optical frame id")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _main(argv) -> int:
    a = parser().parse_args(argv)
    check_output_bag(a.out_bag, a.force)  # before the (long) matching
    if a.gt_filter is not None and a.gt_filter <= 0:
        raise CliError("--gt-filter must be > 0 (degrees)")
    if not 0 < a.ratio <= 1:
        raise CliError("--ratio must be in (0, 1]")
    seq = tum.load_sequence(a.seq_dir)
    camera = tum.camera_for(a.seq_dir, a.camera, a.intrinsics, a.distortion)
    pairs = tum.frame_pairs(len(seq.stamps), a.step, a.stride, a.max_pairs)
    if not pairs:
        raise CliError(f"{len(seq.stamps)} frames give no pair with --step {a.step}")
    frames = tum.match_pairs(seq, camera, pairs, a.detector, a.ratio, a.max_features, a.gt_filter,
                             a.frame_id, show_progress=not a.quiet, weights=a.weights)
    write_matches_bag(a.out_bag, frames, a.storage, FLOAT32 if a.float32 else FLOAT64, overwrite=a.force)
    n = [len(f.f1) for f in frames]
    print(f"wrote {a.out_bag}: {len(frames)} pairs (step {a.step}), camera {camera.name}, "
          f"{min(n)}-{max(n)} matches per pair" + (f", gt-filter {a.gt_filter} deg" if a.gt_filter else "")
          + (f", weights {a.weights}" if a.weights != "none" else ""))
    return 0


def main(argv=None) -> int:
    return run("relpose_record_tum", _main, argv)


if __name__ == "__main__":
    sys.exit(main())
