"""Results table of a batch run: one Parquet file per finished chunk plus a JSON manifest.

    OUT/manifest.json            source, chunking, parameters, package version (+ summary when done)
    OUT/chunk-0000042.parquet    the rows of chunk 42, written to a temporary file, fsynced, renamed

A chunk file exists completely or not at all (rename is atomic), and each chunk has exactly one
file name, so a restart skips the finished chunks and a kill -9 loses at most the chunks in flight,
never duplicating or corrupting a row.
"""
from __future__ import annotations

import fcntl
import json
import os
import re
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

MANIFEST = "manifest.json"
LOCK = ".lock"
FORMAT = 1
_CHUNK = re.compile(r"^chunk-(\d{7})\.parquet$")
_f64, _i64, _i32, _str = pa.float64(), pa.int64(), pa.int32(), pa.string()
SCHEMA = pa.schema([
    ("pair_id", _i64), ("id1", _i64), ("id2", _i64), ("name1", _str), ("name2", _str),
    ("chunk", _i32), ("status", _str), ("certified", pa.bool_()), ("method", _str), ("error", _str),
    ("num_matches", _i32), ("num_used", _i32), ("num_inliers", _i32), ("num_undistort_failed", _i32),
    ("cost", _f64), ("lower_bound", _f64), ("gap", _f64), ("relative_gap", _f64),
    ("geometric_cost", _f64), ("R", pa.list_(_f64, 9)), ("t", pa.list_(_f64, 3)),
    ("inliers", pa.binary()),  # np.packbits of the inlier mask over the pair's input matches
    ("focal_px", _f64), ("solve_time_s", _f64), ("task_time_s", _f64), ("task_cpu_s", _f64), ("worker", _str),
    ("package_version", _str), ("params", _str),
])
# manifest keys that must agree for a run to resume into an existing output folder
RESUME_KEYS = ("format", "source_kind", "source_fingerprint", "num_pairs", "chunk_size", "params")


class StoreError(ValueError):
    """The output folder cannot be used (other run, not ours); one line meant for the user."""


class ResultStore:
    """The output folder of one batch run."""

    def __init__(self, out):
        self.out = Path(out)
        self._lock = None

    def close(self) -> None:
        """Release the folder (also released by the OS when the process dies)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def _take_lock(self) -> None:
        self._lock = open(self.out / LOCK, "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.close()
            raise StoreError(f"another relpose_batch run is writing to {self.out}") from None

    # ---------------------------------------------------------------------------------- open
    def open(self, manifest: dict, force: bool = False) -> set[int]:
        """Start or resume a run described by manifest; returns the finished chunk indices.

        force: drop the previous results (only files this store made) and start again.
        """
        manifest = {"format": FORMAT, **manifest}
        if self.out.exists() and not self.out.is_dir():
            raise StoreError(f"--out {self.out} exists and is not a folder")
        if self.out.is_dir() and self._lock is None:
            self._take_lock()
        old = self.manifest()
        if force:
            self._clear()
        elif old is not None:
            diff = [k for k in RESUME_KEYS if old.get(k) != manifest.get(k)]
            if diff:
                raise StoreError(f"{self.out} holds a run with different {', '.join(diff)}; "
                                 "use --force to replace it or choose another --out")
            manifest = {**old, **{k: manifest[k] for k in manifest if k not in RESUME_KEYS}}
        elif self.out.is_dir() and any(p.name != LOCK for p in self.out.iterdir()):
            raise StoreError(f"--out {self.out} is not empty and holds no batch run")
        self.out.mkdir(parents=True, exist_ok=True)
        if self._lock is None:
            self._take_lock()
        for tmp in self.out.glob(".tmp-*"):  # a killed writer's leftovers: never results
            tmp.unlink()
        manifest.pop("complete", None)
        manifest.pop("summary", None)
        self._write_json(MANIFEST, manifest)
        return self.finished()

    def manifest(self) -> dict | None:
        path = self.out / MANIFEST
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise StoreError(f"unreadable {path}: {exc}") from None

    def finished(self) -> set[int]:
        if not self.out.is_dir():
            return set()
        return {int(m.group(1)) for p in self.out.iterdir() if (m := _CHUNK.match(p.name))}

    # --------------------------------------------------------------------------------- write
    def write_chunk(self, chunk: int, rows: list[dict]) -> Path:
        """Write one chunk's rows atomically (temporary file, fsync, rename, fsync of the folder)."""
        table = pa.Table.from_pylist([{k: r.get(k) for k in SCHEMA.names} for r in rows], schema=SCHEMA)
        final = self.out / f"chunk-{chunk:07d}.parquet"
        tmp = self.out / f".tmp-{os.getpid()}-{final.name}"
        pq.write_table(table, tmp)
        _fsync(tmp)
        os.replace(tmp, final)
        _fsync(self.out)
        return final

    def finalize(self, summary: dict) -> None:
        self._write_json(MANIFEST, {**(self.manifest() or {}), "complete": True, "summary": summary})

    # ---------------------------------------------------------------------------------- read
    def read_table(self) -> pa.Table:
        """All finished rows, ordered by chunk then pair id."""
        files = sorted(p for p in self.out.iterdir() if _CHUNK.match(p.name)) if self.out.is_dir() else []
        if not files:
            return SCHEMA.empty_table()
        table = pa.concat_tables([pq.read_table(p, schema=SCHEMA) for p in files])
        return table.sort_by([("chunk", "ascending"), ("pair_id", "ascending")])

    # ------------------------------------------------------------------------------- helpers
    def _clear(self) -> None:
        if not self.out.is_dir():
            return
        for p in self.out.iterdir():
            if _CHUNK.match(p.name) or p.name == MANIFEST or p.name.startswith(".tmp-"):
                p.unlink()

    def _write_json(self, name: str, doc: dict) -> None:
        tmp = self.out / f".tmp-{os.getpid()}-{name}"
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
        _fsync(tmp)
        os.replace(tmp, self.out / name)
        _fsync(self.out)


def read_results(out) -> pa.Table:
    """The rows of a batch output folder."""
    return ResultStore(out).read_table()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
