"""Frames (8-bit image + camera model + stamp) -> CameraMatches, no ROS.

Extractor.view(): detect once per frame and undistort the keypoints to bearings;
match_views(): ratio test (+ mutual check), repeated locations dropped, optional grid bucketing;
FrontEnd.push(): streaming, the reference chosen by keyframes.ReferenceSelector (node, bag recorder);
match_pairs(): given (i, j) index pairs of a random-access sequence (TUM recorder).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple
from collections.abc import Callable

import numpy as np

from relpose_ros.data.frames import MatchFrame
from relpose_ros.frontend import matching as mt
from relpose_ros.frontend.camera import CameraModel
from relpose_ros.frontend.keyframes import ReferenceSelector, SelectionConfig
from relpose_ros.progress import progress


@dataclass(frozen=True)
class FrontendConfig:
    detector: str = "sift"
    max_features: int = 2000
    ratio: float = 0.8  # Lowe's ratio
    mutual: bool = True  # ratio test both ways + mutual best match
    grid: tuple = (8, 6)  # bucketing cells (cols, rows) over the current image
    per_cell: int = 0  # keep at most this many matches per cell (0: no bucketing)
    weights: str = "none"  # per-match weights: none | scale (matching.scale_weights)
    selection: SelectionConfig = field(default_factory=SelectionConfig)

    def __post_init__(self):
        if self.detector not in mt.DETECTORS:
            raise mt.FeatureError(f"unknown detector {self.detector!r}; expected one of {', '.join(mt.DETECTORS)}")
        if self.weights not in mt.WEIGHTINGS:
            raise mt.FeatureError(f"unknown weighting {self.weights!r}; expected one of {', '.join(mt.WEIGHTINGS)}")
        if not 0 < self.ratio <= 1 or self.max_features < 1 or self.per_cell < 0:
            raise mt.FeatureError("need 0 < ratio <= 1, max_features >= 1, per_cell >= 0")
        if len(self.grid) != 2 or min(self.grid) < 1:
            raise mt.FeatureError(f"grid must be two positive numbers (cols, rows), got {self.grid}")


@dataclass(frozen=True, eq=False)
class ImageFrame:
    stamp_ns: int
    image: np.ndarray  # (H, W) uint8
    camera: CameraModel
    frame_id: str = ""


@dataclass(frozen=True, eq=False)
class View:
    """One frame after detection: features and their bearings."""

    stamp_ns: int
    frame_id: str
    camera: CameraModel
    size: tuple  # (width, height) of the image
    features: mt.Features
    bearings: np.ndarray  # (K, 3)


@dataclass(frozen=True, eq=False)
class CameraMatches:
    """Matches of a reference view (camera 1) and the current view (camera 2)."""

    ref_stamp_ns: int
    stamp_ns: int
    ref_frame_id: str
    f1: np.ndarray  # (N, 3) unit bearings, reference camera
    f2: np.ndarray  # (N, 3) unit bearings, current camera
    points1: np.ndarray  # (N, 2) distorted pixels
    points2: np.ndarray
    sizes1: np.ndarray  # (N,) keypoint sizes (px)
    sizes2: np.ndarray
    focal_px: float  # geometric mean of both views' focal lengths
    weighting: str = "none"

    def __len__(self) -> int:
        return len(self.f1)

    @property
    def weights(self) -> np.ndarray | None:
        """Per-match weights of `weighting` over these matches (None for "none")."""
        return mt.scale_weights(self.sizes1, self.sizes2) if self.weighting == "scale" else None

    def select(self, mask) -> CameraMatches:
        """The subset mask (weights are recomputed over it)."""
        m = np.asarray(mask)
        return replace(self, f1=self.f1[m], f2=self.f2[m], points1=self.points1[m],
                       points2=self.points2[m], sizes1=self.sizes1[m], sizes2=self.sizes2[m])

    def to_match_frame(self, frame_id: str | None = None, R=None, t=None) -> MatchFrame:
        """MatchFrame stamped with the current view; frame_id defaults to the reference camera's."""
        return MatchFrame(self.stamp_ns, self.ref_frame_id if frame_id is None else frame_id,
                          self.f1, self.f2, self.weights, R, t, self.focal_px)


class Extractor:
    """Detector built once; view() detects and undistorts."""

    def __init__(self, config: FrontendConfig = FrontendConfig()):
        self.config = config
        self._detector = mt.make_detector(config.detector, config.max_features)

    def view(self, frame: ImageFrame) -> View:
        img, cam = frame.image, frame.camera
        if img.ndim != 2 or img.dtype != np.uint8:
            raise ValueError(f"front-end needs an 8-bit single-channel image, got {img.dtype} {img.shape}")
        h, w = img.shape
        if cam.width and cam.height and (cam.width, cam.height) != (w, h):
            raise ValueError(f"image size {w}x{h} does not match camera_info size {cam.width}x{cam.height}")
        feats = mt.detect(img, self._detector)
        f = cam.bearings(feats.points)
        ok = np.isfinite(f).all(axis=1)
        if not ok.all():  # keypoints the camera model cannot undistort are not matched
            feats = mt.Features(feats.points[ok], None if feats.descriptors is None else feats.descriptors[ok],
                                None if feats.sizes is None else feats.sizes[ok])
            f = f[ok]
        return View(int(frame.stamp_ns), frame.frame_id, cam, (w, h), feats, f)


def match_views(ref: View, cur: View, config: FrontendConfig) -> CameraMatches:
    """Ratio test (+ mutual), unique locations, then bucketing over the current image."""
    idx, score = mt.match_scored(ref.features, cur.features, config.ratio, config.mutual)
    keep = mt.unique_mask(ref.features, cur.features, idx)
    idx, score = idx[keep], score[keep]
    pts2 = cur.features.points[idx[:, 1]]
    keep = mt.bucket(pts2, score, *cur.size, *config.grid, config.per_cell)
    idx = idx[keep]
    a, b = ref.features, cur.features
    return CameraMatches(ref.stamp_ns, cur.stamp_ns, ref.frame_id, ref.bearings[idx[:, 0]],
                         cur.bearings[idx[:, 1]], a.points[idx[:, 0]], b.points[idx[:, 1]],
                         a.sizes[idx[:, 0]], b.sizes[idx[:, 1]],
                         float(np.sqrt(ref.camera.focal_px * cur.camera.focal_px)), config.weights)


class Step(NamedTuple):
    """What FrontEnd.push did with a frame."""

    matches: CameraMatches | None  # None: no reference yet (first frame, or after reset())
    keyframe: bool  # the frame became the reference keyframe (mode keyframe)
    num_features: int


class FrontEnd:
    """Streaming front-end: push frames in stamp order, get matches against the chosen reference."""

    def __init__(self, config: FrontendConfig = FrontendConfig()):
        self.config = config
        self.extractor = Extractor(config)
        self.selector = ReferenceSelector(config.selection)

    def push(self, frame: ImageFrame) -> Step:
        """ValueError (bad frame) leaves the state unchanged."""
        view = self.extractor.view(frame)
        ref = self.selector.reference()
        if ref is not None and view.stamp_ns <= ref.stamp_ns:
            raise ValueError(f"frame stamp {view.stamp_ns} ns is not after the reference's {ref.stamp_ns} ns")
        m = None if ref is None else match_views(ref, view, self.config)
        key = self.selector.update(view, None if m is None else m.f1, None if m is None else m.f2)
        return Step(m, key, len(view.features.points))

    def reset(self) -> None:
        self.selector.reset()


def match_pairs(frame_at: Callable[[int], ImageFrame], pairs, config: FrontendConfig = FrontendConfig(),
                show_progress: bool = False) -> list[CameraMatches]:
    """CameraMatches of each (i, j) in pairs; each frame is detected once and forgotten once no
    later pair needs it."""
    pairs = [(int(i), int(j)) for i, j in pairs]
    last_use = {k: n for n, p in enumerate(pairs) for k in p}
    extractor = Extractor(config)
    cache: dict = {}
    out = []
    for n, (i, j) in enumerate(progress(pairs, label="matching", enabled=show_progress)):
        for k in (i, j):
            if k not in cache:
                cache[k] = extractor.view(frame_at(k))
        out.append(match_views(cache[i], cache[j], config))
        for k in {i, j}:
            if last_use[k] == n:
                del cache[k]
    return out
