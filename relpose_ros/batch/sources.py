"""Pair sources of a batch run: a COLMAP database, or a plain list of tasks (synthetic, tests).

A source has `kind`, `path`, `num_pairs`, `fingerprint` (changes when its pairs change) and
`chunks(chunk_size, skip)`, yielding (chunk index, [PairTask]) for the chunks not in skip. Chunk k
holds pairs k*chunk_size .. (k+1)*chunk_size - 1 in the source's fixed order, so a resumed run
cuts the same chunks.
"""
from __future__ import annotations

import hashlib

import numpy as np

from relpose_ros.batch.colmap_db import ColmapDatabase, image_ids
from relpose_ros.batch.tasks import PairTask


def num_chunks(num_pairs: int, chunk_size: int) -> int:
    return -(-num_pairs // chunk_size)


class ListSource:
    """Tasks held in memory, in list order."""

    kind = "list"

    def __init__(self, tasks, name: str = "tasks"):
        self.tasks = list(tasks)
        self.path = name
        self.num_pairs = len(self.tasks)
        h = hashlib.sha256()
        for t in self.tasks:
            h.update(np.int64(t.pair_id).tobytes() + np.asarray(t.a, float).tobytes()[:64])
        self.fingerprint = h.hexdigest()

    def chunks(self, chunk_size: int, skip=frozenset()):
        for k in range(num_chunks(self.num_pairs, chunk_size)):
            if k not in skip:
                yield k, self.tasks[k * chunk_size:(k + 1) * chunk_size]


class ColmapSource:
    """Every pair of a COLMAP database's `matches` table, ascending pair id, matched pixels and the
    two cameras per task (undistortion to bearings runs in the workers)."""

    kind = "colmap"

    def __init__(self, path):
        self.db = ColmapDatabase(path)
        self.path = str(self.db.path)
        rows = self.db.pair_counts()
        self.pair_ids = [r[0] for r in rows]
        self.num_pairs = len(rows)
        self.fingerprint = hashlib.sha256(np.asarray(rows, dtype=np.int64).tobytes()).hexdigest()

    def chunks(self, chunk_size: int, skip=frozenset()):
        for k in range(num_chunks(self.num_pairs, chunk_size)):
            if k in skip:
                continue
            ids = self.pair_ids[k * chunk_size:(k + 1) * chunk_size]
            yield k, [self._task(pid, m) for pid, m in self.db.matches(ids[0], ids[-1])]

    def _task(self, pid: int, m: np.ndarray) -> PairTask:
        i1, i2 = image_ids(pid)
        names = [self.db.images.get(i, (f"<missing image {i}>", None))[0] for i in (i1, i2)]
        try:
            cams = (self.db.camera_of(i1), self.db.camera_of(i2))
            k1, k2 = self.db.keypoints(i1), self.db.keypoints(i2)
            if len(m) and (m[:, 0].max() >= len(k1) or m[:, 1].max() >= len(k2)):
                raise ValueError(f"match index beyond the keypoints ({len(k1)}, {len(k2)})")
        except (KeyError, ValueError) as exc:
            err = f"image {exc} not in the database" if isinstance(exc, KeyError) else str(exc)
            return PairTask(pid, i1, i2, *names, np.zeros((0, 2)), np.zeros((0, 2)), error=err)
        return PairTask(pid, i1, i2, *names, k1[m[:, 0]], k2[m[:, 1]], cameras=cams)

    def close(self) -> None:
        self.db.close()
