"""Image bags (rosbags, no ROS install): camera images + CameraInfo + optional ground truth.

write_image_bag(): rosbag2 with sensor_msgs/Image, sensor_msgs/CameraInfo (same header stamps) and
the camera's ground-truth pose in the world as geometry_msgs/PoseStamped, nav_msgs/Odometry or
tf2_msgs/TFMessage. ImageBag reads any rosbag2 or ROS 1 bag (rosbags.highlevel.AnyReader): the image
messages of a topic paired with the CameraInfo of the same stamp, and a ground-truth table.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple
from collections.abc import Iterator

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from scipy.spatial.transform import Rotation

from msg_adapters.camera_info import camera_info_parts
from msg_adapters.image import pack_image

from relpose_ros.data.bags import STORAGES, BagError, stamp_to_ns, typestore

IMAGE_TOPIC = "/camera/image_raw"
INFO_TOPIC = "/camera/camera_info"
GT_POSE_TOPIC = "/camera/ground_truth"
IMAGE_TYPE, INFO_TYPE = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
GT_TYPES = {"pose": "geometry_msgs/msg/PoseStamped", "odometry": "nav_msgs/msg/Odometry",
            "tf": "tf2_msgs/msg/TFMessage"}


class ImageRecord(NamedTuple):
    stamp_ns: int
    image: np.ndarray  # (H, W) or (H, W, C) as `encoding` wants
    encoding: str


# ---------------------------------------------------------------------------------------- write
def _header(ts, stamp_ns: int, frame_id: str):
    Time, Header = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9)), frame_id=frame_id)


def image_message(ts, rec: ImageRecord, frame_id: str):
    p = pack_image(rec.image, rec.encoding)
    return ts.types[IMAGE_TYPE](header=_header(ts, rec.stamp_ns, frame_id), height=p["height"],
                                width=p["width"], encoding=p["encoding"], is_bigendian=p["is_bigendian"],
                                step=p["step"], data=np.frombuffer(p["data"], np.uint8))


def info_message(ts, stamp_ns: int, frame_id: str, intrinsics):
    """CameraInfo from (K, D, model, width, height)."""
    p = camera_info_parts(*intrinsics)
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                       do_rectify=False)
    return ts.types[INFO_TYPE](header=_header(ts, stamp_ns, frame_id), height=p["height"],
                               width=p["width"], distortion_model=p["distortion_model"], d=p["d"],
                               k=p["k"], r=p["r"], p=p["p"], binning_x=0, binning_y=0, roi=roi)


def gt_message(ts, kind: str, stamp_ns: int, T_wc: np.ndarray, world: str, child: str):
    """The pose T_wc (4x4) as a PoseStamped, Odometry or one-transform TFMessage."""
    T = ts.types
    x, y, z, w = Rotation.from_matrix(T_wc[:3, :3]).as_quat()
    pos, q = T_wc[:3, 3].astype(float), T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)
    head = _header(ts, stamp_ns, world)
    if kind == "tf":
        tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](*pos), rotation=q)
        stamped = T["geometry_msgs/msg/TransformStamped"](header=head, child_frame_id=child, transform=tr)
        return T[GT_TYPES["tf"]](transforms=[stamped])
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](*pos), orientation=q)
    if kind == "pose":
        return T[GT_TYPES["pose"]](header=head, pose=pose)
    cov = np.zeros(36)
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](0, 0, 0),
                                           angular=T["geometry_msgs/msg/Vector3"](0, 0, 0)), covariance=cov)
    return T[GT_TYPES["odometry"]](header=head, child_frame_id=child,
                                   pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                                   twist=twist)


def write_image_bag(path, records, intrinsics, poses=None, *, gt_kind: str = "pose",
                    frame_id: str = "camera_optical", world_frame: str = "world",
                    image_topic: str = IMAGE_TOPIC, info_topic: str = INFO_TOPIC,
                    gt_topic: str = GT_POSE_TOPIC, storage: str = "mcap") -> Path:
    """A new rosbag2: each ImageRecord with a CameraInfo of the same stamp; poses: optional
    [(stamp_ns, T_wc 4x4)] of the camera in world_frame, written as gt_kind on gt_topic."""
    path = Path(path)
    if path.exists():
        raise BagError(f"{path} exists already, not overwriting")
    if gt_kind not in GT_TYPES or storage not in STORAGES:
        raise BagError(f"gt_kind must be one of {', '.join(GT_TYPES)}, storage one of {', '.join(STORAGES)}")
    ts = typestore()
    with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage]) as w:
        ci = w.add_connection(image_topic, IMAGE_TYPE, typestore=ts)
        cc = w.add_connection(info_topic, INFO_TYPE, typestore=ts)
        cg = w.add_connection(gt_topic, GT_TYPES[gt_kind], typestore=ts) if poses is not None else None
        for stamp, T in poses or ():
            w.write(cg, stamp, ts.serialize_cdr(gt_message(ts, gt_kind, stamp, T, world_frame, frame_id),
                                                GT_TYPES[gt_kind]))
        for rec in records:
            w.write(ci, rec.stamp_ns, ts.serialize_cdr(image_message(ts, rec, frame_id), IMAGE_TYPE))
            w.write(cc, rec.stamp_ns, ts.serialize_cdr(info_message(ts, rec.stamp_ns, frame_id, intrinsics),
                                                       INFO_TYPE))
    return path


# ----------------------------------------------------------------------------------------- read
class PoseTable(NamedTuple):
    """Ground-truth poses of a body in the world: stamps_ns (M,), poses (M, 7) = tx ty tz qx qy qz qw."""

    stamps_ns: np.ndarray
    poses: np.ndarray


@dataclass
class PairedImage:
    """An image message and the CameraInfo paired with it (both deserialized, rosbags classes)."""

    stamp_ns: int
    image: object
    info: object


class ImageBag:
    """Read side: `with ImageBag(path, image_topic, info_topic) as bag: bag.ground_truth(...); bag.images()`."""

    def __init__(self, path, image_topic: str = IMAGE_TOPIC, info_topic: str = INFO_TOPIC,
                 sync_tolerance_ns: int = 0):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"bag not found: {self.path}")
        self.image_topic, self.info_topic, self.tol = image_topic, info_topic, int(sync_tolerance_ns)
        self.unpaired = 0  # images without a CameraInfo within the tolerance (after images())
        self._reader = None

    def __enter__(self):
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except Exception as exc:  # rosbags raises several reader errors
            raise BagError(f"cannot read bag {self.path}: {type(exc).__name__}: {exc}") from None
        self._check(self.image_topic, (IMAGE_TYPE,))
        self._check(self.info_topic, (INFO_TYPE,))
        return self

    def __exit__(self, *exc):
        self._reader.close()

    def _check(self, topic: str, types) -> str:
        topics = {c.topic: c.msgtype for c in self._reader.connections}
        if topic not in topics:
            raise BagError(f"{self.path} has no topic {topic} (topics: {', '.join(sorted(topics)) or 'none'})")
        if topics[topic] not in types:
            raise BagError(f"{self.path}: {topic} has type {topics[topic]}, expected {' or '.join(types)}")
        return topics[topic]

    @property
    def num_images(self) -> int:
        """Messages on the image topic."""
        return sum(c.msgcount for c in self._reader.connections if c.topic == self.image_topic)

    def _messages(self, topic: str):
        conns = [c for c in self._reader.connections if c.topic == topic]
        for conn, _, raw in self._reader.messages(connections=conns):
            yield self._reader.deserialize(raw, conn.msgtype)

    def ground_truth(self, topic: str, parent: str | None = None, child: str | None = None) -> PoseTable:
        """The topic's poses (PoseStamped, Odometry, or the TFMessage transforms parent -> child),
        sorted by stamp; BagError when there are fewer than two."""
        kind = {v: k for k, v in GT_TYPES.items()}[self._check(topic, tuple(GT_TYPES.values()))]
        if kind == "tf" and not (parent and child):
            raise BagError(f"{topic} is a TFMessage topic: give the parent and child frame ids")
        rows = []
        for msg in self._messages(topic):
            items = ([(t.header, t.transform.translation, t.transform.rotation) for t in msg.transforms
                      if t.header.frame_id == parent and t.child_frame_id == child] if kind == "tf" else
                     [(msg.header, *_pose_parts(msg.pose.pose if kind == "odometry" else msg.pose))])
            rows += [(stamp_to_ns(h.stamp), p.x, p.y, p.z, q.x, q.y, q.z, q.w) for h, p, q in items]
        if len(rows) < 2:
            what = f" for {parent} -> {child}" if kind == "tf" else ""
            raise BagError(f"{self.path}: fewer than 2 ground-truth poses on {topic}{what}")
        stamps = np.array([r[0] for r in rows], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        return PoseTable(stamps[order], np.array([r[1:] for r in rows], dtype=float)[order])

    def images(self) -> Iterator[PairedImage]:
        """Image messages in bag order, each with the CameraInfo nearest in stamp (within the
        tolerance); images without one are counted in self.unpaired."""
        infos = {stamp_to_ns(m.header.stamp): m for m in self._messages(self.info_topic)}
        if not infos:
            raise BagError(f"{self.path}: no CameraInfo messages on {self.info_topic}")
        stamps = np.array(sorted(infos), dtype=np.int64)
        for img in self._messages(self.image_topic):
            s = stamp_to_ns(img.header.stamp)
            k = int(np.clip(np.searchsorted(stamps, s), 1, len(stamps) - 1)) if len(stamps) > 1 else 0
            best = min((stamps[k - 1], stamps[k]) if len(stamps) > 1 else (stamps[0],), key=lambda x: abs(x - s))
            if abs(int(best) - s) > self.tol:
                self.unpaired += 1
                continue
            yield PairedImage(s, img, infos[int(best)])


def _pose_parts(pose):
    return pose.position, pose.orientation
