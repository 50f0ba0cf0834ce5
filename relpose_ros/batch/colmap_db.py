"""COLMAP database (SQLite) access with sqlite3: cameras, images, keypoints, matches, and
`two_view_geometries` rows.

Encoding (COLMAP's database.cc): pair_id = MAX_NUM_IMAGES * image_id1 + image_id2 with
image_id1 < image_id2, match rows (idx in image_id1, idx in image_id2) as uint32; keypoints
float32 (rows, cols >= 2, x y first); camera params and the F, E, H, qvec (w x y z), tvec blobs
float64, matrices row-major. A two-view pose is cam2_from_cam1 (x2 = R_c x1 + t_c); ours is
camera 2 in camera 1 (X1 = R X2 + s t), so R_c = R^T, t_c = -R^T t.
"""
from __future__ import annotations

import sqlite3
from collections import OrderedDict
from pathlib import Path

import numpy as np

from relpose_ros.batch.camera_models import ColmapCamera

MAX_NUM_IMAGES = 2147483647
# COLMAP's TwoViewGeometry::ConfigurationType
CONFIGS = {"UNDEFINED": 0, "DEGENERATE": 1, "CALIBRATED": 2, "UNCALIBRATED": 3, "PLANAR": 4,
           "PANORAMIC": 5, "PLANAR_OR_PANORAMIC": 6, "WATERMARK": 7, "MULTIPLE": 8, "CALIBRATED_RIG": 9}
CONFIG_NAMES = {v: k for k, v in CONFIGS.items()}

# The tables this module reads and writes, as COLMAP creates them (rig/frame tables omitted).
SCHEMA = (
    "CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, "
    "model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, "
    "prior_focal_length INTEGER NOT NULL)",
    "CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, "
    "name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, "
    "CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647), "
    "FOREIGN KEY(camera_id) REFERENCES cameras(camera_id))",
    "CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, "
    "cols INTEGER NOT NULL, data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)",
    "CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, "
    "cols INTEGER NOT NULL, data BLOB)",
    "CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, "
    "rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB, E BLOB, "
    "H BLOB, qvec BLOB, tvec BLOB)",
)


class ColmapError(ValueError):
    """Missing or malformed COLMAP database; the message is one line meant for the user."""


# ----------------------------------------------------------------------------------- encoding
def pair_id(image_id1: int, image_id2: int) -> int:
    """COLMAP's pair id of an unordered image pair."""
    a, b = int(image_id1), int(image_id2)
    if a == b or min(a, b) < 0 or max(a, b) >= MAX_NUM_IMAGES:
        raise ValueError(f"invalid image pair ({a}, {b})")
    a, b = min(a, b), max(a, b)
    return MAX_NUM_IMAGES * a + b


def image_ids(pid: int) -> tuple[int, int]:
    """(image_id1, image_id2) of a pair id, image_id1 < image_id2."""
    a, b = divmod(int(pid), MAX_NUM_IMAGES)
    return a, b


def array_to_blob(a, dtype) -> bytes:
    return np.ascontiguousarray(a, dtype=dtype).tobytes()


def blob_to_array(blob, dtype, shape) -> np.ndarray:
    """A copy of the blob as an array of shape (one entry may be -1); None is an empty blob."""
    a = np.frombuffer(blob or b"", dtype=dtype)
    try:
        return a.reshape(shape).copy()
    except ValueError:
        raise ColmapError(f"blob of {a.size} {np.dtype(dtype).name} values, expected shape {shape}") from None


# -------------------------------------------------------------------------------------- reader
class ColmapDatabase:
    """Read-only view of a COLMAP database; keypoints are cached per image (LRU)."""

    def __init__(self, path, cache_images: int = 4096):
        self.path = Path(path)
        if not self.path.is_file():
            raise ColmapError(f"COLMAP database not found: {self.path}")
        try:
            self._db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True)
            tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as exc:
            raise ColmapError(f"{self.path} is not a SQLite database: {exc}") from None
        missing = {"cameras", "images", "keypoints", "matches"} - tables
        if missing:
            raise ColmapError(f"{self.path} is not a COLMAP database (missing tables: {', '.join(sorted(missing))})")
        self.cameras = {r[0]: ColmapCamera(r[0], r[1], r[2], r[3], tuple(blob_to_array(r[4], np.float64, (-1,))))
                        for r in self._db.execute("SELECT camera_id, model, width, height, params FROM cameras")}
        self.images = {r[0]: (r[1], r[2]) for r in self._db.execute("SELECT image_id, name, camera_id FROM images")}
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = cache_images

    def close(self) -> None:
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def camera_of(self, image_id: int) -> ColmapCamera:
        return self.cameras[self.images[image_id][1]]

    def name_of(self, image_id: int) -> str:
        return self.images[image_id][0]

    def keypoints(self, image_id: int) -> np.ndarray:
        """(K, 2) float64 pixel positions of an image (zero rows if it has none)."""
        if image_id in self._cache:
            self._cache.move_to_end(image_id)
            return self._cache[image_id]
        row = self._db.execute("SELECT rows, cols, data FROM keypoints WHERE image_id = ?", (image_id,)).fetchone()
        kp = np.zeros((0, 2)) if row is None or row[0] == 0 else \
            blob_to_array(row[2], np.float32, (row[0], row[1]))[:, :2].astype(np.float64)
        self._cache[image_id] = kp
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return kp

    def pair_counts(self) -> list[tuple[int, int]]:
        """(pair id, number of matches) of every row of the `matches` table, ascending pair id."""
        return [tuple(r) for r in self._db.execute("SELECT pair_id, rows FROM matches ORDER BY pair_id")]

    def matches(self, lo: int, hi: int):
        """Yield (pair_id, (M, 2) uint32 match rows) for lo <= pair_id <= hi, ascending."""
        return iter_matches(self._db, lo, hi)


def iter_matches(conn, lo: int, hi: int):
    """(pair_id, (M, 2) uint32 match rows) of the `matches` rows with lo <= pair_id <= hi, ascending."""
    cur = conn.execute("SELECT pair_id, rows, cols, data FROM matches WHERE pair_id BETWEEN ? AND ? "
                       "ORDER BY pair_id", (int(lo), int(hi)))
    for pid, rows, cols, data in cur:
        if rows and cols != 2:
            raise ColmapError(f"pair {pid}: matches have {cols} columns, expected 2")
        yield pid, blob_to_array(data, np.uint32, (rows, 2))


# -------------------------------------------------------------------------------------- writer
def create_tables(conn: sqlite3.Connection) -> None:
    """Create the tables of SCHEMA that are missing."""
    for sql in SCHEMA:
        conn.execute(sql)


def write_camera(conn, model: int, width: int, height: int, params, camera_id: int | None = None) -> int:
    cur = conn.execute("INSERT INTO cameras (camera_id, model, width, height, params, prior_focal_length) "
                       "VALUES (?, ?, ?, ?, ?, 1)",
                       (camera_id, int(model), int(width), int(height), array_to_blob(params, np.float64)))
    return int(cur.lastrowid)


def write_image(conn, name: str, camera_id: int, image_id: int | None = None) -> int:
    cur = conn.execute("INSERT INTO images (image_id, name, camera_id) VALUES (?, ?, ?)",
                       (image_id, name, int(camera_id)))
    return int(cur.lastrowid)


def write_keypoints(conn, image_id: int, xy) -> None:
    kp = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    conn.execute("INSERT OR REPLACE INTO keypoints (image_id, rows, cols, data) VALUES (?, ?, 2, ?)",
                 (int(image_id), len(kp), array_to_blob(kp, np.float32)))


def write_matches(conn, image_id1: int, image_id2: int, rows) -> int:
    """Store match rows (idx in image_id1, idx in image_id2) under the pair's id (columns swapped if
    image_id1 > image_id2, as COLMAP does); returns the pair id."""
    m = np.asarray(rows, dtype=np.uint32).reshape(-1, 2)
    if image_id1 > image_id2:
        m = m[:, ::-1]
    pid = pair_id(image_id1, image_id2)
    conn.execute("INSERT OR REPLACE INTO matches (pair_id, rows, cols, data) VALUES (?, ?, 2, ?)",
                 (pid, len(m), array_to_blob(m, np.uint32)))
    return pid


def two_view_columns(conn) -> set:
    return {r[1] for r in conn.execute("PRAGMA table_info(two_view_geometries)")}


def write_two_view_geometry(conn, pid: int, inlier_rows, config: int, E=None, F=None, H=None,
                            qvec=None, tvec=None, columns: set | None = None) -> None:
    """Insert or replace one `two_view_geometries` row (pose columns only where the schema has them)."""
    columns = two_view_columns(conn) if columns is None else columns
    m = np.asarray(inlier_rows, dtype=np.uint32).reshape(-1, 2)
    values = {"pair_id": int(pid), "rows": len(m), "cols": 2, "data": array_to_blob(m, np.uint32),
              "config": int(config)}
    for name, a in (("F", F), ("E", E), ("H", H), ("qvec", qvec), ("tvec", tvec)):
        if name in columns:
            values[name] = None if a is None else array_to_blob(a, np.float64)
    names = ", ".join(values)
    conn.execute(f"INSERT OR REPLACE INTO two_view_geometries ({names}) VALUES "
                 f"({', '.join('?' * len(values))})", tuple(values.values()))


def read_two_view_geometries(path) -> dict:
    """{pair_id: dict(config, inliers (M, 2), E, F, qvec, tvec)} of a database (pose keys None if absent)."""
    conn = sqlite3.connect(f"file:{Path(path)}?mode=ro", uri=True)
    try:
        cols = two_view_columns(conn)
        pose = [c for c in ("qvec", "tvec") if c in cols]
        sql = f"SELECT pair_id, rows, data, config, E, F{''.join(', ' + c for c in pose)} FROM two_view_geometries"
        out = {}
        for r in conn.execute(sql):
            d = {"config": r[3], "inliers": blob_to_array(r[2], np.uint32, (r[1], 2)),
                 "E": _mat(r[4], 3), "F": _mat(r[5], 3), "qvec": None, "tvec": None}
            for k, c in enumerate(pose):
                d[c] = None if r[6 + k] is None or len(r[6 + k]) == 0 else np.frombuffer(r[6 + k], np.float64).copy()
            out[r[0]] = d
        return out
    finally:
        conn.close()


def _mat(blob, n):
    return None if blob is None or len(blob) == 0 else np.frombuffer(blob, np.float64).reshape(n, n).copy()


# ------------------------------------------------------------------ our results -> two-view rows
# status -> COLMAP configuration: a pose (certified or not) is CALIBRATED; pure rotation is
# PANORAMIC; twofold-ambiguous is PLANAR_OR_PANORAMIC; anything without a pose is DEGENERATE.
STATUS_CONFIG = {"certified": "CALIBRATED", "uncertified": "CALIBRATED", "pure_rotation": "PANORAMIC",
                 "ambiguous": "PLANAR_OR_PANORAMIC"}


def config_for_status(status: str) -> int:
    return CONFIGS[STATUS_CONFIG.get(status, "DEGENERATE")]


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0.0]])


def two_view_from_pose(R, t, K1, K2) -> dict:
    """COLMAP's E, F, H (infinite homography), qvec (w x y z), tvec of cam2_from_cam1 for our pose
    (camera 2 in camera 1, X1 = R X2 + s t): x2^T E x1 = 0, E = [t_c]x R_c, F = K2^-T E K1^-1."""
    from scipy.spatial.transform import Rotation

    R, t = np.asarray(R, float).reshape(3, 3), np.asarray(t, float).reshape(3)
    Rc, tc = R.T, -R.T @ t
    E = skew(tc) @ Rc
    F = np.linalg.inv(K2).T @ E @ np.linalg.inv(K1)
    H = K2 @ Rc @ np.linalg.inv(K1)
    x, y, z, w = Rotation.from_matrix(Rc).as_quat()
    return {"E": E, "F": F / np.linalg.norm(F), "H": H / H[2, 2], "qvec": np.array([w, x, y, z]), "tvec": tc}


def write_results(path, rows, inlier_masks, slice_size: int = 10_000) -> int:
    """Fill `two_view_geometries` of the database at path from result rows (dicts with pair_id,
    status, R, t) and their boolean inlier masks over the pair's `matches` rows, in one transaction;
    existing rows of those pairs are replaced. Returns the number of rows written."""
    with ColmapDatabase(path) as db:  # only posed pairs need K, and their cameras are supported
        cams = {i: db.camera_of(i) for i in db.images}
    order = sorted(range(len(rows)), key=lambda k: rows[k]["pair_id"])
    conn = sqlite3.connect(str(path))
    try:
        with conn:
            create_tables(conn)
            cols = two_view_columns(conn)
            for s0 in range(0, len(order), slice_size):
                part = order[s0:s0 + slice_size]
                lo, hi = rows[part[0]]["pair_id"], rows[part[-1]]["pair_id"]
                matches = dict(iter_matches(conn, lo, hi))
                for k in part:
                    _write_result(conn, rows[k], inlier_masks[k], matches.get(rows[k]["pair_id"]), cams, cols)
    finally:
        conn.close()
    return len(rows)


def _write_result(conn, row, mask, m, cams, cols) -> None:
    pid = row["pair_id"]
    i1, i2 = image_ids(pid)
    pose = row["R"] is not None and row["t"] is not None and m is not None
    geo = two_view_from_pose(row["R"], row["t"], cams[i1].K, cams[i2].K) if pose else {}
    config = config_for_status(row["status"]) if pose else CONFIGS["DEGENERATE"]
    inl = m[np.asarray(mask, bool)] if pose else np.zeros((0, 2))
    write_two_view_geometry(conn, pid, inl, config, columns=cols, **geo)
