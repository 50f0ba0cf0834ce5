"""Pair images with the CameraInfo of the same stamp (no ROS; messages are opaque objects).

Both streams arrive in stamp order, in any interleaving. An image is paired with the nearest
unused CameraInfo within `tolerance_ns`. It is rejected (with the reason) when it can no longer be
paired: a CameraInfo newer than its stamp + tolerance has arrived without a match (unsynchronised
stamps), it waited `timeout_s` (wall time) without one (missing camera_info), or more than
`max_pending` images wait.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import NamedTuple


class Rejected(NamedTuple):
    stamp_ns: int
    image: object
    reason: str


class Paired(NamedTuple):
    stamp_ns: int
    image: object
    info: object


def stamp_text(ns: int) -> str:
    return f"{ns // 10**9}.{ns % 10**9:09d}"


class StampSync:
    def __init__(self, tolerance_ns: int = 0, timeout_s: float = 1.0, max_pending: int = 10,
                 info_topic: str = "camera_info"):
        self.tol, self.timeout, self.max_pending = int(tolerance_ns), float(timeout_s), int(max_pending)
        self.info_topic = info_topic
        self._images: OrderedDict = OrderedDict()  # stamp -> (image, arrival time)
        self._infos: OrderedDict = OrderedDict()  # stamp -> info (unused ones, newest last)
        self._newest_info: int | None = None

    @property
    def pending(self) -> int:
        return len(self._images)

    def add_image(self, stamp_ns: int, image, now: float):
        """-> (list[Paired], list[Rejected])."""
        self._images[int(stamp_ns)] = (image, now)
        return self._match(now)

    def add_info(self, stamp_ns: int, info, now: float):
        """-> (list[Paired], list[Rejected])."""
        stamp_ns = int(stamp_ns)
        self._infos[stamp_ns] = info
        self._newest_info = stamp_ns if self._newest_info is None else max(self._newest_info, stamp_ns)
        while len(self._infos) > self.max_pending:
            self._infos.popitem(last=False)
        return self._match(now)

    def expire(self, now: float):
        """Images that waited longer than the timeout -> list[Rejected]."""
        return self._match(now)[1]

    def clear(self):
        """Drop everything waiting; returns the images as list[Rejected]."""
        out = [Rejected(s, img, "shutting down") for s, (img, _) in self._images.items()]
        self._images.clear()
        self._infos.clear()
        return out

    def _match(self, now: float):
        paired, rejected = [], []
        for s in list(self._images):
            img, arrived = self._images[s]
            info_stamp = self._nearest_info(s)
            if info_stamp is not None:
                paired.append(Paired(s, img, self._infos.pop(info_stamp)))
            else:
                reason = self._hopeless(s, arrived, now)
                if reason is None:
                    continue
                rejected.append(Rejected(s, img, reason))
            del self._images[s]
        while len(self._images) > self.max_pending:
            s, (img, _) = self._images.popitem(last=False)
            rejected.append(Rejected(s, img, f"{self._missing(s)} ({self.max_pending} images waiting)"))
        return paired, rejected

    def _nearest_info(self, s: int) -> int | None:
        near = [t for t in self._infos if abs(t - s) <= self.tol]
        return min(near, key=lambda t: abs(t - s)) if near else None

    def _hopeless(self, s: int, arrived: float, now: float) -> str | None:
        if self._newest_info is not None and self._newest_info > s + self.tol:
            nearest = min(list(self._infos) or [self._newest_info], key=lambda t: abs(t - s))
            return (f"unsynchronised stamps: no camera_info within {self.tol} ns of image stamp "
                    f"{stamp_text(s)} (nearest camera_info {stamp_text(nearest)}, "
                    f"{(nearest - s) / 1e9:+.6f} s)")
        if now - arrived > self.timeout:
            return f"{self._missing(s)} after {self.timeout:g} s"
        return None

    def _missing(self, s: int) -> str:
        if self._newest_info is None:
            return f"missing camera_info: nothing received on {self.info_topic} for image stamp {stamp_text(s)}"
        return (f"missing camera_info: none with stamp {stamp_text(s)} on {self.info_topic} "
                f"(newest {stamp_text(self._newest_info)})")
