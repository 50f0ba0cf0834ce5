"""Which earlier view each new frame is matched against (the reference), no ROS.

mode "every": frame k is matched against frame k - step (step 1 = consecutive frames).
mode "keyframe": every frame is matched against the current keyframe; after the match the frame
becomes the new keyframe when the median parallax (angle between matched bearings, rotation
included) reaches parallax_deg or fewer than min_matches survived. The first frame is the first
keyframe and has no reference.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

MODES = ("every", "keyframe")


@dataclass(frozen=True)
class SelectionConfig:
    mode: str = "every"
    step: int = 1  # mode every: pair frame k with frame k - step
    parallax_deg: float = 5.0  # mode keyframe: new keyframe at this median parallax ...
    min_matches: int = 50  # ... or below this many matches

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"unknown selection mode {self.mode!r}; expected one of {', '.join(MODES)}")
        if self.step < 1 or self.parallax_deg <= 0 or self.min_matches < 0:
            raise ValueError("need step >= 1, parallax_deg > 0, min_matches >= 0")


def median_parallax_deg(f1: np.ndarray, f2: np.ndarray) -> float:
    """Median angle (deg) between matched bearings; 0 without matches."""
    if len(f1) == 0:
        return 0.0
    c = np.clip(np.einsum("ij,ij->i", f1, f2), -1.0, 1.0)
    return float(np.degrees(np.median(np.arccos(c))))


class ReferenceSelector:
    """State of the reference choice; views are opaque objects to it."""

    def __init__(self, config: SelectionConfig = SelectionConfig()):
        self.config = config
        self._recent: deque = deque(maxlen=config.step)
        self._keyframe = None

    def reference(self):
        """The view the next frame is matched against, or None (too few frames so far)."""
        if self.config.mode == "keyframe":
            return self._keyframe
        return self._recent[0] if len(self._recent) == self.config.step else None

    def update(self, view, f1: np.ndarray | None = None, f2: np.ndarray | None = None) -> bool:
        """Record view after it was matched (f1, f2: its matches; None = it had no reference).
        Returns True when it became the keyframe (mode keyframe)."""
        if self.config.mode == "every":
            self._recent.append(view)
            return False
        switch = (self._keyframe is None or f1 is None or len(f1) < self.config.min_matches
                  or median_parallax_deg(f1, f2) >= self.config.parallax_deg)
        if switch:
            self._keyframe = view
        return switch

    def reset(self) -> None:
        self._recent.clear()
        self._keyframe = None
