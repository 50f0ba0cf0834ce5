"""Pairs from a folder of rosbag2 bags with /matches (read with relpose_ros.data.bags).

Every /matches message is one pair: id1 = the bag's index in name order, id2 = the message's
index in the bag, pair_id = id1 * 2**32 + id2, name1 = the bag's folder name, name2 = the stamp
(ns). A malformed message is a pair with an error (reported as invalid_input); a bag that cannot be
read is one such pair with id2 = -1.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from relpose_ros.batch.sources import num_chunks
from relpose_ros.batch.tasks import PairTask
from relpose_ros.data.bags import CLOUD_TYPE, MATCHES_TOPIC, BagError, frame_from_messages, read_raw, typestore

BAG_ID_SHIFT = 2**32


def find_bags(folder) -> list[Path]:
    """rosbag2 folders (with metadata.yaml) in folder, or folder itself if it is one, by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BagError(f"not a folder: {folder}")
    if (folder / "metadata.yaml").is_file():
        return [folder]
    bags = sorted(p for p in folder.iterdir() if (p / "metadata.yaml").is_file())
    if not bags:
        raise BagError(f"{folder} holds no rosbag2 folder (a sub-folder with metadata.yaml)")
    return bags


class BagSource:
    """All /matches messages of the bags of a folder, bag by bag, in bag order."""

    kind = "bags"

    def __init__(self, folder):
        self.path = str(Path(folder))
        self.bags = find_bags(folder)
        self._raw: dict[int, list | str] = {}
        self._index = []  # (bag index, message index or -1)
        h = hashlib.sha256()
        for b, bag in enumerate(self.bags):
            msgs = self._messages(b)
            n = len(msgs) if isinstance(msgs, list) else 0
            self._index += [(b, i) for i in range(n)] if n else [(b, -1)]
            h.update(f"{bag.name}:{n}".encode())
            for stamp, data in msgs if isinstance(msgs, list) else ():
                h.update(f"{stamp}:{len(data)}".encode())
            self._raw.pop(b, None)  # keep memory bounded: reread when its chunk comes
        self.num_pairs = len(self._index)
        self.fingerprint = h.hexdigest()

    def _messages(self, b: int):
        """[(bag stamp, CDR bytes)] of bag b's /matches, or the reason it cannot be read."""
        if b not in self._raw:
            self._raw.clear()
            try:
                self._raw[b] = read_raw(self.bags[b], topics=(MATCHES_TOPIC,))[MATCHES_TOPIC]
            except BagError as exc:
                self._raw[b] = str(exc)
        return self._raw[b]

    def chunks(self, chunk_size: int, skip=frozenset()):
        ts = typestore()
        for k in range(num_chunks(self.num_pairs, chunk_size)):
            if k not in skip:
                yield k, [self._task(ts, b, i) for b, i in self._index[k * chunk_size:(k + 1) * chunk_size]]

    def _task(self, ts, b: int, i: int) -> PairTask:
        pid, name = b * BAG_ID_SHIFT + (i if i >= 0 else BAG_ID_SHIFT - 1), self.bags[b].name
        msgs = self._messages(b)
        if isinstance(msgs, str) or i < 0:
            return _error(pid, b, i, name, "", msgs if isinstance(msgs, str) else "bag has no /matches message")
        stamp, data = msgs[i]
        try:
            fr = frame_from_messages(ts.deserialize_cdr(data, CLOUD_TYPE))
        except Exception as exc:  # noqa: BLE001 - corrupt CDR or layout: this pair only
            return _error(pid, b, i, name, str(stamp), f"malformed {MATCHES_TOPIC} message #{i}: {exc}")
        return PairTask(pid, b, i, name, str(fr.stamp_ns), fr.f1, fr.f2, weights=fr.weights, focal_px=fr.focal_px)

    def close(self) -> None:
        self._raw.clear()


def _error(pid, b, i, name1, name2, reason) -> PairTask:
    return PairTask(pid, b, i, name1, name2, np.zeros((0, 3)), np.zeros((0, 3)), error=reason)
