"""TUM RGB-D sequences (no ROS): frames, interpolated ground truth, cameras, image pairs.

A sequence folder as the benchmark ships it: `rgb.txt` (`stamp filename`), `groundtruth.txt`
(`stamp tx ty tz qx qy qz qw`, camera-to-world of the colour camera's optical centre) and `rgb/*.png`.
Relative ground truth of pair (i, j): T_12 = inv(T_w1) @ T_w2 (camera j in camera i),
with the metric translation (its direction is the solver's t).
Matching is the camera front-end's (relpose_ros.frontend.pipeline.match_pairs); this module only
reads the sequence.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from relpose_ros.data.ground_truth import PoseTrack, interpolate_poses, relative_pose  # noqa: F401

MAX_GT_GAP_S = 0.05  # an image stamp farther than this from any ground-truth row is rejected


class TumError(ValueError):
    """Bad or incomplete sequence input; the message is one line meant for the user."""


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with OpenCV radial-tangential distortion (k1 k2 p1 p2 k3)."""

    name: str
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def model(self):
        """The front-end's CameraModel (plumb_bob; image size not checked)."""
        from relpose_ros.frontend.camera import CameraModel

        return CameraModel(self.K, self.dist, "plumb_bob")


CAMERAS = {
    "freiburg1": Camera("freiburg1", 517.306408, 516.469215, 318.643040, 255.313989,
                        (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)),
    "freiburg2": Camera("freiburg2", 520.908620, 521.007327, 325.141442, 249.701764,
                        (0.231222, -0.784899, -0.003257, -0.000105, 0.917205)),
    "freiburg3": Camera("freiburg3", 535.4, 539.2, 320.1, 247.6),  # images already undistorted
}


@dataclass(frozen=True)
class TumSequence:
    """Frames of a sequence with their camera-to-world poses interpolated to the image stamps."""

    folder: Path
    stamps: np.ndarray  # (M,) float seconds
    images: tuple  # M image paths
    T_wc: np.ndarray  # (M, 4, 4)

    def relative_pose(self, i: int, j: int) -> np.ndarray:
        """T_ij = inv(T_wi) @ T_wj: camera j in camera i (4x4, metric)."""
        return relative_pose(self.T_wc[i], self.T_wc[j])


def camera_for(folder, name: str | None = None, intrinsics=None, distortion=None) -> Camera:
    """Camera from explicit intrinsics (fx fy cx cy), a name, or the folder name (fr1/freiburg1 ...)."""
    if intrinsics is not None:
        if len(intrinsics) != 4:
            raise TumError("intrinsics must be 4 numbers: fx fy cx cy")
        dist = tuple(distortion) if distortion is not None else (0.0,) * 5
        if len(dist) != 5:
            raise TumError("distortion must be 5 numbers: k1 k2 p1 p2 k3")
        return Camera("custom", *map(float, intrinsics), tuple(map(float, dist)))
    key = name or _camera_key(Path(folder).resolve().name)
    if key is None:
        raise TumError(f"unknown camera for folder {Path(folder).name!r}: pass --camera "
                       f"{'|'.join(CAMERAS)} or --intrinsics fx fy cx cy")
    key = _camera_key(key) or key
    if key not in CAMERAS:
        raise TumError(f"unknown camera {name!r}; expected one of {', '.join(CAMERAS)}")
    return CAMERAS[key]


def _camera_key(text: str) -> str | None:
    m = re.search(r"(?:freiburg|fr)([123])(?!\d)", text.lower())
    return f"freiburg{m.group(1)}" if m else None


def load_sequence(folder, max_gap_s: float = MAX_GT_GAP_S) -> TumSequence:
    """Read rgb.txt and groundtruth.txt; keep frames with ground truth within max_gap_s."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TumError(f"not a folder: {folder}")
    rgb = _read_table(folder / "rgb.txt", 2)
    gt = _read_table(folder / "groundtruth.txt", 8)
    stamps = np.array([float(r[0]) for r in rgb])
    images = tuple(folder / r[1] for r in rgb)
    gt_arr = np.array(gt, dtype=float)
    track = PoseTrack([stamp_ns(t) for t in gt_arr[:, 0]], gt_arr[:, 1:8], max_gap_s)
    stamps_ns = np.array([stamp_ns(t) for t in stamps], dtype=np.int64)
    keep = track.covers(stamps_ns)
    if keep.sum() < 2:
        raise TumError(f"{folder}: fewer than 2 frames have ground truth within {max_gap_s} s")
    stamps, images = stamps[keep], tuple(p for p, k in zip(images, keep) if k)
    return TumSequence(folder, stamps, images, track.at(stamps_ns[keep]))


def _read_table(path: Path, ncols: int) -> list[list[str]]:
    if not path.is_file():
        raise TumError(f"missing {path.name} in {path.parent}")
    rows = []
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) < ncols:
            raise TumError(f"{path.name} line {n}: expected {ncols} columns, got {len(parts)}")
        if ncols > 2:
            try:
                [float(p) for p in parts[:ncols]]
            except ValueError:
                raise TumError(f"{path.name} line {n}: not a number") from None
        rows.append(parts[:ncols])
    if not rows:
        raise TumError(f"{path.name} in {path.parent} has no rows")
    return rows


def frame_pairs(num_frames: int, step: int = 5, stride: int = 1, max_pairs: int | None = None):
    """Pairs (i, i + step) for i = 0, stride, 2 stride ... (at most max_pairs)."""
    if step < 1 or stride < 1:
        raise TumError("pair step and stride must be >= 1")
    pairs = [(i, i + step) for i in range(0, num_frames - step, stride)]
    return pairs[:max_pairs] if max_pairs else pairs


def stamp_ns(seconds: float) -> int:
    """Float seconds (TUM stamps, microsecond resolution) -> integer nanoseconds, rounded to µs."""
    return int(round(seconds * 1e6)) * 1000


def match_pairs(seq: TumSequence, camera: Camera, pairs, detector: str = "sift", ratio: float = 0.8,
                max_features: int = 2000, gt_filter_deg: float | None = None,
                frame_id: str = "camera_optical", show_progress: bool = False,
                weights: str = "none") -> list:
    """MatchFrame per pair (i, j): bearings of matched keypoints, ground truth T_ij, stamp of j.

    gt_filter_deg: drop matches whose epipolar_error_deg w.r.t. ground truth exceeds it.
    weights: "none" (MatchFrame.weights None) or "scale" (matching.scale_weights of the two
    keypoint sizes over the kept matches: inverse variances of the keypoint positions).
    """
    from relpose_ros.data.features import gt_filtered
    from relpose_ros.frontend.matching import FeatureError
    from relpose_ros.frontend.pipeline import FrontendConfig

    try:
        config = FrontendConfig(detector, max_features, ratio, weights=weights)
    except FeatureError as exc:
        raise TumError(str(exc)) from None
    out = []
    for (i, j), m in zip(pairs, camera_matches(seq, camera, pairs, config, show_progress)):
        T = seq.relative_pose(i, j)
        if gt_filter_deg is not None:
            m = gt_filtered(m, T, gt_filter_deg)
        out.append(m.to_match_frame(frame_id, T[:3, :3], T[:3, 3]))
    return out


def camera_matches(seq: TumSequence, camera: Camera, pairs, config, show_progress: bool = False):
    """frontend CameraMatches of each pair, stamps from the sequence (stamp_ns)."""
    from relpose_ros.data.features import load_gray
    from relpose_ros.frontend.pipeline import ImageFrame, match_pairs as match_frames

    model = camera.model()

    def frame_at(k):
        return ImageFrame(stamp_ns(seq.stamps[k]), load_gray(seq.images[k]), model)

    return match_frames(frame_at, pairs, config, show_progress)

