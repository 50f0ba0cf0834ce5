"""relpose_record_bag IN_BAG OUT_BAG: camera images (any rosbag2 or ROS 1 bag) -> matches bag.

The camera front-end of relpose_frontend run offline: images paired with the CameraInfo of the
same stamp, features matched against the reference view (every frame k - step, or keyframes),
bearings written as the /matches bag relpose_replay consumes. Optional ground truth from a
PoseStamped, Odometry or TFMessage topic (pose of a body in the world), interpolated to the image
stamps and moved to the camera with --camera-in-body; frames without ground truth within
--gt-max-gap are skipped, as relpose_record_tum does.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from msg_adapters.camera_info import intrinsics_from_msg
from msg_adapters.image import image_from_msg
from msg_adapters.pointcloud import FLOAT32, FLOAT64

from relpose_ros.cli.common import CliError, run
from relpose_ros.data.bags import STORAGES, write_matches_bag
from relpose_ros.data.features import gt_filtered
from relpose_ros.data.ground_truth import PoseTrack, relative_pose
from relpose_ros.data.image_bags import IMAGE_TOPIC, INFO_TOPIC, ImageBag
from relpose_ros.frontend.camera import CameraModel
from relpose_ros.frontend.images import to_gray8
from relpose_ros.frontend.keyframes import MODES, SelectionConfig
from relpose_ros.frontend.matching import DETECTORS, WEIGHTINGS
from relpose_ros.frontend.pipeline import FrontEnd, FrontendConfig, ImageFrame
from relpose_ros.progress import progress

MAX_GT_GAP_S = 0.05


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="relpose_record_bag", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("in_bag", help="input bag (rosbag2 folder or ROS 1 .bag)")
    p.add_argument("out_bag", help="output matches bag folder (must not exist unless --force)")
    p.add_argument("--force", action="store_true", help="replace an existing output bag")
    g = p.add_argument_group("input")
    g.add_argument("--image-topic", default=IMAGE_TOPIC)
    g.add_argument("--camera-info-topic", default=INFO_TOPIC)
    g.add_argument("--sync-tolerance", type=float, default=0.0, metavar="S",
                   help="largest |image - camera_info| stamp difference that pairs them (default 0)")
    g.add_argument("--gt-topic", default=None, help="ground truth: PoseStamped, Odometry or TFMessage topic")
    g.add_argument("--gt-parent", default=None, help="TFMessage: parent (world) frame id")
    g.add_argument("--gt-child", default=None, help="TFMessage: child (body) frame id")
    g.add_argument("--camera-in-body", type=float, nargs=7, metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
                   default=None, help="pose of the camera optical frame in the ground-truth body frame")
    g.add_argument("--gt-max-gap", type=float, default=MAX_GT_GAP_S, metavar="S",
                   help=f"skip images farther than S from a ground-truth pose (default {MAX_GT_GAP_S})")
    f = p.add_argument_group("front-end")
    f.add_argument("--detector", choices=DETECTORS, default="sift")
    f.add_argument("--max-features", type=int, default=2000)
    f.add_argument("--ratio", type=float, default=0.8, help="Lowe ratio (default 0.8)")
    f.add_argument("--no-mutual", action="store_true", help="forward ratio test only")
    f.add_argument("--grid", type=int, nargs=2, default=(8, 6), metavar=("COLS", "ROWS"))
    f.add_argument("--per-cell", type=int, default=0, help="bucketing: matches kept per cell (0: off)")
    f.add_argument("--weights", choices=WEIGHTINGS, default="none")
    f.add_argument("--selection", choices=MODES, default="every")
    f.add_argument("--step", type=int, default=1, help="selection every: frame k against k - STEP")
    f.add_argument("--keyframe-parallax", type=float, default=5.0, metavar="DEG")
    f.add_argument("--keyframe-min-matches", type=int, default=50)
    f.add_argument("--gt-filter", type=float, default=None, metavar="DEG",
                   help="drop matches whose angular epipolar error w.r.t. ground truth exceeds DEG")
    o = p.add_argument_group("output")
    o.add_argument("--max-pairs", type=int, default=None, help="record at most this many pairs")
    o.add_argument("--storage", choices=tuple(STORAGES), default="mcap")
    o.add_argument("--float32", action="store_true", help="FLOAT32 fields (default FLOAT64)")
    o.add_argument("--frame-id", default=None, help="frame id of /matches (default: the images' frame_id)")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _check_output(path: Path, force: bool) -> None:
    if not path.exists():
        return
    if not force:
        raise CliError(f"{path} exists already (pass --force to replace it)")
    if not (path.is_dir() and ((path / "metadata.yaml").is_file() or not any(path.iterdir()))):
        raise CliError(f"{path} is not a bag folder: refusing to replace it even with --force")
    shutil.rmtree(path)


def _config(a) -> FrontendConfig:
    sel = SelectionConfig(a.selection, a.step, a.keyframe_parallax, a.keyframe_min_matches)
    return FrontendConfig(a.detector, a.max_features, a.ratio, not a.no_mutual, tuple(a.grid), a.per_cell,
                          a.weights, sel)


def _extrinsic(values) -> np.ndarray:
    T = np.eye(4)
    if values is not None:
        T[:3, :3] = Rotation.from_quat(values[3:]).as_matrix()
        T[:3, 3] = values[:3]
    return T


class GroundTruth:
    """Camera-to-world poses at image stamps: a PoseTrack of the body and the camera-in-body pose."""

    def __init__(self, table, T_bc: np.ndarray, max_gap_s: float):
        self.track, self.T_bc = PoseTrack(table.stamps_ns, table.poses, max_gap_s), T_bc

    def covers(self, stamp_ns: int) -> bool:
        return bool(self.track.covers(stamp_ns)[0])

    def T_wc(self, stamp_ns: int) -> np.ndarray:
        return self.track.at(stamp_ns)[0] @ self.T_bc


def _frame(paired) -> ImageFrame:
    K, D, model, w, h = intrinsics_from_msg(paired.info)
    img = paired.image
    return ImageFrame(paired.stamp_ns, to_gray8(image_from_msg(img), img.encoding),
                      CameraModel(K, D, model, w, h), img.header.frame_id)


def record(a) -> tuple[list, dict]:
    """MatchFrames of the input bag and counts of what happened to its images."""
    frontend = FrontEnd(_config(a))
    counts = dict.fromkeys(("images", "no_gt", "no_reference"), 0)
    frames = []
    with ImageBag(a.in_bag, a.image_topic, a.camera_info_topic, round(a.sync_tolerance * 1e9)) as bag:
        gt = None
        if a.gt_topic:
            gt = GroundTruth(bag.ground_truth(a.gt_topic, a.gt_parent, a.gt_child),
                             _extrinsic(a.camera_in_body), a.gt_max_gap)
        for paired in progress(bag.images(), total=bag.num_images, label="matching", enabled=not a.quiet):
            counts["images"] += 1
            if gt is not None and not gt.covers(paired.stamp_ns):
                counts["no_gt"] += 1
                continue
            try:
                step = frontend.push(_frame(paired))
            except ValueError as exc:
                raise CliError(f"image at stamp {paired.stamp_ns} ns: {exc}") from None
            m = step.matches
            if m is None:
                counts["no_reference"] += 1
                continue
            R = t = None
            if gt is not None:
                T = relative_pose(gt.T_wc(m.ref_stamp_ns), gt.T_wc(m.stamp_ns))
                R, t = T[:3, :3], T[:3, 3]
                if a.gt_filter is not None:
                    m = gt_filtered(m, T, a.gt_filter)
            frames.append(m.to_match_frame(a.frame_id, R, t))
            if a.max_pairs and len(frames) >= a.max_pairs:
                break
        counts["unpaired"] = bag.unpaired
    return frames, counts


def _main(argv) -> int:
    a = parser().parse_args(argv)
    out = Path(a.out_bag)
    if a.gt_filter is not None and (a.gt_filter <= 0 or not a.gt_topic):
        raise CliError("--gt-filter needs --gt-topic and a value > 0 (degrees)")
    _config(a)  # option errors before anything is touched
    _check_output(out, a.force)
    frames, counts = record(a)
    if not frames:
        raise CliError(f"no pairs from {counts['images']} paired images ({counts['unpaired']} without "
                       f"camera_info, {counts['no_gt']} without ground truth)")
    write_matches_bag(out, frames, a.storage, FLOAT32 if a.float32 else FLOAT64)
    n = [len(f.f1) for f in frames]
    print(f"wrote {out}: {len(frames)} pairs from {counts['images']} images, {min(n)}-{max(n)} matches per pair"
          + (f"; skipped {counts['unpaired']} images without camera_info" if counts["unpaired"] else "")
          + (f"; skipped {counts['no_gt']} without ground truth" if counts["no_gt"] else ""))
    return 0


def main(argv=None) -> int:
    return run("relpose_record_bag", _main, argv)


if __name__ == "__main__":
    sys.exit(main())
