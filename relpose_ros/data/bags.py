"""Matches bags (rosbag2 via `rosbags`, no ROS install needed): write and read MatchFrames.

Topics: /matches (sensor_msgs/msg/PointCloud2, layout of msg_adapters.pointcloud) and
/ground_truth/relative_pose (geometry_msgs/msg/PoseStamped, T_12 = camera 2 in camera 1, metric
translation), both with header.stamp = the current view's stamp; the bag timestamp is that stamp.
Storage: MCAP by default, sqlite3 as an option; rosbag2 format version 9 (Jazzy). MCAP files get
their CRCs filled in after writing and checked before reading (relpose_ros.data.mcap_crc); sqlite3
files are read after sqlite's own integrity check.
"""
from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path
from struct import error as struct_error

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from msg_adapters.pointcloud import FLOAT64, pack_matches, unpack_focal_px, unpack_matches

from relpose_ros.data.frames import MatchFrame
from relpose_ros.data.mcap_crc import McapCorrupt, add_crcs, verify_crcs

MATCHES_TOPIC = "/matches"
GT_TOPIC = "/ground_truth/relative_pose"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class BagError(ValueError):
    """Missing, corrupt or unsuitable bag; the message is one line meant for the user."""


def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


# ------------------------------------------------------------------------------------- messages
def _header(ts, stamp_ns: int, frame_id: str):
    Time, Header = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9)), frame_id=frame_id)


def cloud_message(ts, frame: MatchFrame, datatype: int = FLOAT64):
    """rosbags PointCloud2 of one frame, exactly the node's input layout."""
    PointField, Cloud = ts.types["sensor_msgs/msg/PointField"], ts.types[CLOUD_TYPE]
    p = pack_matches(frame.f1, frame.f2, frame.weights, datatype, frame.focal_px)
    fields = [PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in p["fields"]]
    return Cloud(header=_header(ts, frame.stamp_ns, frame.frame_id), height=p["height"],
                 width=p["width"], fields=fields, is_bigendian=p["is_bigendian"],
                 point_step=p["point_step"], row_step=p["row_step"],
                 data=np.frombuffer(p["data"], dtype=np.uint8), is_dense=True)


def pose_message(ts, frame: MatchFrame):
    """rosbags PoseStamped of the ground truth T_12 of one frame."""
    T = ts.types
    x, y, z, w = Rotation.from_matrix(frame.R).as_quat()
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](*map(float, frame.t)),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x, y, z, w))
    return T[POSE_TYPE](header=_header(ts, frame.stamp_ns, frame.frame_id), pose=pose)


def frame_from_messages(cloud, pose=None) -> MatchFrame:
    """Deserialized PointCloud2 (+ optional PoseStamped) -> MatchFrame (ValueError if malformed)."""
    fields = [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields]
    buf = cloud.data.tobytes()
    f1, f2, w = unpack_matches(fields, cloud.point_step, cloud.row_step, cloud.width, cloud.height, buf,
                               cloud.is_bigendian)
    focal = unpack_focal_px(fields, cloud.point_step, cloud.width, buf, cloud.is_bigendian)
    R = t = None
    if pose is not None:
        q, p = pose.pose.orientation, pose.pose.position
        R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        t = np.array([p.x, p.y, p.z])
    return MatchFrame(stamp_to_ns(cloud.header.stamp), cloud.header.frame_id, f1, f2, w, R, t, focal)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


# ---------------------------------------------------------------------------------------- write
def check_output_bag(path, force: bool = False) -> Path:
    """Refuse an existing output (BagError) unless force and it is a bag folder (or empty)."""
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not force:
            raise BagError(f"{path} exists already, not overwriting (use --force)")
        if not path.is_dir() or (any(path.iterdir()) and not (path / "metadata.yaml").exists()):
            raise BagError(f"{path} exists and is not a bag folder; not removing it even with --force")
    return path


def write_matches_bag(path, frames, storage: str = "mcap", datatype: int = FLOAT64,
                      overwrite: bool = False) -> Path:
    """Write frames (MatchFrame; R/t None -> no ground-truth message) to a new bag folder.

    overwrite: replace an existing bag folder (see check_output_bag); never anything else."""
    path = check_output_bag(path, overwrite)
    if storage not in STORAGES:
        raise BagError(f"unknown storage {storage!r}; expected one of {', '.join(STORAGES)}")
    if path.exists():
        shutil.rmtree(path)
    ts = typestore()
    try:
        with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage]) as w:
            cm = w.add_connection(MATCHES_TOPIC, CLOUD_TYPE, typestore=ts)
            cg = w.add_connection(GT_TOPIC, POSE_TYPE, typestore=ts)
            for fr in frames:
                w.write(cm, fr.stamp_ns, ts.serialize_cdr(cloud_message(ts, fr, datatype), CLOUD_TYPE))
                if fr.R is not None:
                    w.write(cg, fr.stamp_ns, ts.serialize_cdr(pose_message(ts, fr), POSE_TYPE))
        for mcap in path.glob("*.mcap"):
            add_crcs(mcap)
    except OSError as exc:
        raise BagError(f"cannot write bag {path}: {exc.strerror or exc}") from None
    return path


def check_integrity(path) -> list[str]:
    """Storage-level checks before reading: BagError when corrupt, else warnings (e.g. no CRCs)."""
    warnings = []
    for mcap in sorted(Path(path).glob("*.mcap")):
        try:
            report = verify_crcs(mcap)
        except (McapCorrupt, struct_error) as exc:
            raise BagError(f"{path}: corrupt MCAP file {mcap.name}: {exc}") from None
        if not report.data_crc:
            warnings.append(f"{mcap.name} has no data-section CRC: corruption inside message data "
                            "can only be found where its chunks carry CRCs")
    for db in sorted(Path(path).glob("*.db3")):
        try:
            with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
                result = con.execute("PRAGMA integrity_check").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise BagError(f"{path}: corrupt sqlite3 file {db.name}: {exc}") from None
        if result != "ok":
            raise BagError(f"{path}: corrupt sqlite3 file {db.name}: {result}")
    return warnings


# ----------------------------------------------------------------------------------------- read
def read_raw(path, topics=(MATCHES_TOPIC, GT_TOPIC), on_warning=None) -> dict:
    """{topic: [(bag timestamp ns, CDR bytes), ...]} in bag order; BagError on any problem.

    The storage is checked first (check_integrity); its warnings go to on_warning(text) if given."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag not found: {path}")
    for warning in check_integrity(path):
        if on_warning is not None:
            on_warning(warning)
    try:
        with Reader(path) as reader:
            present = {c.topic: c.msgtype for c in reader.connections}
            if MATCHES_TOPIC not in present:
                raise BagError(f"{path} has no {MATCHES_TOPIC} topic (topics: {', '.join(present) or 'none'})")
            for topic, want in ((MATCHES_TOPIC, CLOUD_TYPE), (GT_TOPIC, POSE_TYPE)):
                if topic in present and present[topic] != want:
                    raise BagError(f"{path}: {topic} has type {present[topic]}, expected {want}")
            conns = [c for c in reader.connections if c.topic in topics]
            out: dict = {t: [] for t in topics}
            for conn, stamp, raw in reader.messages(connections=conns):
                out[conn.topic].append((stamp, bytes(raw)))
            return out
    except BagError:
        raise
    except Exception as exc:  # rosbags raises ReaderError, KeyError, struct/yaml/sqlite errors
        raise BagError(f"cannot read bag {path}: {_one_line(exc)}") from None


def read_matches_bag(path) -> list[MatchFrame]:
    """All /matches frames of a bag, each with its ground truth (same stamp) or R = t = None."""
    return frames_from_raw(read_raw(path), path)


def frames_from_raw(raw: dict, path) -> list[MatchFrame]:
    """The MatchFrames of read_raw's output (path only names the bag in errors)."""
    ts = typestore()
    gt = {}
    for _, data in raw[GT_TOPIC]:
        msg = _deserialize(ts, data, POSE_TYPE, path)
        gt[stamp_to_ns(msg.header.stamp)] = msg
    frames = []
    for k, (_, data) in enumerate(raw[MATCHES_TOPIC]):
        cloud = _deserialize(ts, data, CLOUD_TYPE, path)
        try:
            frames.append(frame_from_messages(cloud, gt.get(stamp_to_ns(cloud.header.stamp))))
        except ValueError as exc:
            raise BagError(f"{path}: malformed {MATCHES_TOPIC} message #{k}: {exc}") from None
    return frames


def _deserialize(ts, data, msgtype, path):
    try:
        return ts.deserialize_cdr(data, msgtype)
    except Exception as exc:
        raise BagError(f"{path}: corrupt {msgtype} message: {_one_line(exc)}") from None


def _one_line(exc) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
