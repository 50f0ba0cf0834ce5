"""One recorded input of the node with its ground truth (shared by recorders, bags and replay)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class MatchFrame(NamedTuple):
    """Matches of one image pair and the ground-truth pose of camera 2 in camera 1.

    stamp_ns: the current (second) view's stamp; frame_id: camera-1 optical frame.
    f1, f2: (N, 3) unit bearings; weights: (N,) or None.
    R, t: ground truth X1 = R X2 + t (t metric, not normalized; None if the bag has none).
    focal_px: focal length of the camera in pixels (pixel-aware thresholds), None if unknown.
    """

    stamp_ns: int
    frame_id: str
    f1: np.ndarray
    f2: np.ndarray
    weights: np.ndarray | None
    R: np.ndarray | None
    t: np.ndarray | None
    focal_px: float | None = None
