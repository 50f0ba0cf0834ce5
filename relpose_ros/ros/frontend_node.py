"""ROS 2 node `relpose_frontend` (console script): camera images in, matched bearings out.

sub  image                      sensor_msgs/Image (mono8, mono16, rgb8, bgr8, rgba8, bgra8, 8UC1, 8UC3, 16UC1)
sub  camera_info                sensor_msgs/CameraInfo (plumb_bob, rational_polynomial, equidistant)
pub  matches                    sensor_msgs/PointCloud2, fields b1x..b2z weight focal_px (msg_adapters.pointcloud);
                                header.stamp = current view, frame_id = the reference view's camera frame
pub  matches/reference_stamp    sensor_msgs/TimeReference: header = the matches' header, time_ref = the
                                reference view's stamp, source = this node's name
pub  /diagnostics               diagnostic_msgs/DiagnosticArray, status "<node name>: frontend"

Images and camera_info are paired by stamp (relpose_ros.ros.stamp_sync); a worker thread (keep
newest, drops counted) decodes, runs relpose_ros.frontend.pipeline.FrontEnd and publishes. Bad
input gets an ERROR diagnostic with the reason and nothing is published.
"""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, TimeReference

from msg_adapters.camera_info import intrinsics_from_msg
from msg_adapters.image import image_from_msg
from msg_adapters.ros_messages import ERROR, OK, WARN, cloud_from_matches, diagnostic_array

from relpose_ros.frontend.camera import CameraModel
from relpose_ros.frontend.images import to_gray8
from relpose_ros.frontend.keyframes import SelectionConfig
from relpose_ros.frontend.pipeline import FrontEnd, FrontendConfig, ImageFrame
from relpose_ros.ros.lifecycle import run_node
from relpose_ros.ros.node import OUTPUT_DEPTH
from relpose_ros.ros.stamp_sync import StampSync, stamp_text
from relpose_ros.ros.worker import BoundedWorker

REFERENCE_TOPIC = "matches/reference_stamp"
DIAGNOSTIC_KEYS = ("status", "stamp", "reference_stamp", "num_features", "num_matches", "keyframe",
                   "time_ms", "dropped")

# name: (default, description). All read-only (the front-end is built once). Mirrored in docs/frontend.md.
PARAMETERS = {
    "detector": ("sift", "sift | orb"),
    "max_features": (2000, "features detected per image"),
    "ratio": (0.8, "Lowe's ratio test threshold, (0, 1]"),
    "mutual_check": (True, "ratio test both ways and mutual best match"),
    "grid_cols": (8, "bucketing grid columns"),
    "grid_rows": (6, "bucketing grid rows"),
    "max_per_cell": (0, "keep at most this many matches per grid cell (0: no bucketing)"),
    "weights": ("scale", "per-match weight field: scale (inverse variance from keypoint sizes) | none"),
    "selection": ("every", "reference view: every (frame k - step) | keyframe"),
    "step": (1, "selection every: match frame k with frame k - step"),
    "keyframe_parallax_deg": (5.0, "selection keyframe: new keyframe at this median parallax"),
    "keyframe_min_matches": (50, "selection keyframe: new keyframe below this many matches"),
    "min_matches": (8, "fewer matches: WARN diagnostic, nothing published"),
    "sync_tolerance_s": (0.0, "largest |image stamp - camera_info stamp| that pairs them"),
    "sync_timeout_s": (1.0, "an image without camera_info for this long (wall time) is rejected"),
    "frame_id": ("", "frame_id of matches; empty = the reference image's header.frame_id"),
    "reliable_input": (False, "reliable image/camera_info subscriptions (default best effort: matches any driver)"),
    "queue_size": (2, "decoded frames waiting for the worker; the oldest is dropped when full"),
}


@dataclass(frozen=True)
class FrontendStats:
    """Image accounting. When idle (pending == 0): images == accounted."""

    images: int  # image messages received
    infos: int  # camera_info messages received
    rejected: int  # bad input: ERROR diagnostic, nothing published
    dropped: int  # replaced in the worker queue by a newer frame
    published: int  # matches published
    no_reference: int  # first frame (the first reference): WARN, nothing published
    too_few: int  # fewer than min_matches: WARN, nothing published
    pending: int  # waiting for camera_info, queued or being processed

    @property
    def accounted(self) -> int:
        return self.rejected + self.dropped + self.published + self.no_reference + self.too_few


def _qos(reliable: bool, depth: int) -> QoSProfile:
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


def _ns(stamp) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def _time(ns: int) -> Time:
    return Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9))


class FrontendNode(Node):
    def __init__(self, node_name: str = "relpose_frontend", **kwargs):
        super().__init__(node_name, **kwargs)
        for name, (default, text) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True))
        p = self._param
        self._config = FrontendConfig(p("detector"), p("max_features"), p("ratio"), p("mutual_check"),
                                      (p("grid_cols"), p("grid_rows")), p("max_per_cell"), p("weights"),
                                      SelectionConfig(p("selection"), p("step"), p("keyframe_parallax_deg"),
                                                      p("keyframe_min_matches")))
        self._frontend = FrontEnd(self._config)
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(("images", "infos", "rejected", "published", "no_reference", "too_few"), 0)
        self._closed = False
        out = _qos(True, OUTPUT_DEPTH)
        self._matches_pub = self.create_publisher(PointCloud2, "matches", out)
        self._ref_pub = self.create_publisher(TimeReference, REFERENCE_TOPIC, out)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", out)
        self._worker = BoundedWorker(self._process, p("queue_size"), on_error=self._on_worker_error,
                                     name=f"{node_name}-worker")
        self._worker.start()
        in_qos = _qos(p("reliable_input"), 10)
        self._info_sub = self.create_subscription(CameraInfo, "camera_info", self._on_info, in_qos)
        self._sync = StampSync(round(p("sync_tolerance_s") * 1e9), p("sync_timeout_s"),
                               info_topic=self._info_sub.topic_name)
        self._image_sub = self.create_subscription(Image, "image", self._on_image, in_qos)
        self._timer = self.create_timer(0.1, self._on_timer)
        self.get_logger().info(f"ready: detector={self._config.detector} selection={self._config.selection.mode} "
                               f"input={self._image_sub.topic_name} output={self._matches_pub.topic_name}")

    # ----------------------------------------------------------------------------- public helpers
    def stats(self) -> FrontendStats:
        w = self._worker.stats()
        with self._lock:
            return FrontendStats(dropped=w.dropped, pending=w.pending + self._sync.pending, **self._counts)

    def destroy_node(self):
        if not self._closed:
            self._closed = True
            self._worker.stop()
        return super().destroy_node()

    def _param(self, name):
        return self.get_parameter(name).value

    def _count(self, key: str) -> None:
        with self._lock:
            self._counts[key] += 1

    # ------------------------------------------------------------------------- executor thread
    def _on_image(self, msg: Image) -> None:
        self._count("images")
        with self._lock:
            result = self._sync.add_image(_ns(msg.header.stamp), msg, time.monotonic())
        self._dispatch(*result)

    def _on_info(self, msg: CameraInfo) -> None:
        self._count("infos")
        with self._lock:
            result = self._sync.add_info(_ns(msg.header.stamp), msg, time.monotonic())
        self._dispatch(*result)

    def _on_timer(self) -> None:
        with self._lock:
            rejected = self._sync.expire(time.monotonic())
        self._dispatch([], rejected)

    def _dispatch(self, paired, rejected) -> None:
        for r in rejected:
            self._reject(r.stamp_ns, r.reason)
        for p in paired:
            self._worker.submit(p)

    # --------------------------------------------------------------------------- worker thread
    def _process(self, pair) -> None:
        t0 = time.perf_counter()
        try:
            frame = self._frame(pair.image, pair.info)
            step = self._frontend.push(frame)
        except ValueError as exc:
            return self._reject(pair.stamp_ns, str(exc))
        values = {"stamp": stamp_text(pair.stamp_ns), "num_features": str(step.num_features),
                  "keyframe": "true" if step.keyframe else "false"}
        m = step.matches
        if m is None:
            self._count("no_reference")
            return self._diag(WARN, "no reference view yet (first frame)", values, status="no_reference")
        values.update(reference_stamp=stamp_text(m.ref_stamp_ns), num_matches=str(len(m)),
                      time_ms=repr((time.perf_counter() - t0) * 1e3))
        if len(m) < self._param("min_matches"):
            self._count("too_few")
            return self._diag(WARN, f"{len(m)} matches < min_matches {self._param('min_matches')}", values,
                              status="too_few_matches")
        frame_id = self._param("frame_id") or m.ref_frame_id
        cloud = cloud_from_matches(m.f1, m.f2, m.weights, stamp=_time(m.stamp_ns), frame_id=frame_id,
                                   focal_px=m.focal_px)
        ref = TimeReference(header=cloud.header, time_ref=_time(m.ref_stamp_ns), source=self.get_name())
        self._ref_pub.publish(ref)
        self._matches_pub.publish(cloud)
        self._count("published")
        self._diag(OK, f"{len(m)} matches against {stamp_text(m.ref_stamp_ns)}", values, status="published")

    def _frame(self, img: Image, info: CameraInfo) -> ImageFrame:
        """Decode and validate; ValueError with the reason."""
        K, D, model, width, height = intrinsics_from_msg(info)
        gray = to_gray8(image_from_msg(img), img.encoding)
        return ImageFrame(_ns(img.header.stamp), gray, CameraModel(K, D, model, width, height),
                          img.header.frame_id)

    def _on_worker_error(self, pair, exc: BaseException) -> None:
        self._reject(pair.stamp_ns, f"processing raised {exc!r}")

    def _reject(self, stamp_ns: int, reason: str) -> None:
        self._count("rejected")
        self.get_logger().warning(f"invalid_input: {reason}", throttle_duration_sec=5.0)
        self._diag(ERROR, reason, {"stamp": stamp_text(stamp_ns)}, status="invalid_input")

    def _diag(self, level, message: str, values: dict, status: str) -> None:
        vals = dict.fromkeys(DIAGNOSTIC_KEYS, "")
        vals.update(values, status=status, dropped=str(self._worker.stats().dropped))
        st = DiagnosticStatus(level=level, name=f"{self.get_name()}: frontend", message=f"{status}: {message}",
                              hardware_id=self.get_name(),
                              values=[KeyValue(key=k, value=vals[k]) for k in DIAGNOSTIC_KEYS])
        self._diag_pub.publish(diagnostic_array(st, self.get_clock().now().to_msg()))


def main(args=None) -> int:
    """relpose_frontend: spin until SIGINT/SIGTERM, stop and join the worker; exit code 0."""
    return run_node(FrontendNode, "relpose_frontend", args)


if __name__ == "__main__":
    sys.exit(main())
