"""ROS side of relpose_replay: publish recorded /matches, collect poses and certificate diagnostics.

In-process (default): a RelPoseNode in its own rclpy Context, spun by its own executor thread, next
to a collector node (second executor thread). External: only the collector; a running node answers.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import PointCloud2


class ReplayError(RuntimeError):
    """Replay could not run (no node, discovery timeout); one line for the user."""


@dataclass
class Collected:
    poses: dict = field(default_factory=dict)  # stamp_ns -> (R, t)
    diags: dict = field(default_factory=dict)  # stamp_ns -> (level int, KeyValues + "message")
    dropped: int = 0


def parse_stamp(text: str) -> int | None:
    """Diagnostic KeyValue 'sec.nanosec' (9 digits) -> ns."""
    try:
        sec, _, ns = text.partition(".")
        return int(sec) * 10**9 + int((ns + "000000000")[:9])
    except ValueError:
        return None


class Collector(Node):
    """Publishes /matches (raw CDR), records relative_pose and '<node>: certificate' diagnostics."""

    def __init__(self, target: str, depth: int, pose_topic: str, **kwargs):
        super().__init__("relpose_replay", **kwargs)
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=max(10, depth))
        self.status_name = f"{target}: certificate"
        self.data = Collected()
        self.cond = threading.Condition()
        self.pub = self.create_publisher(PointCloud2, "/matches", qos)
        self.create_subscription(PoseWithCovarianceStamped, pose_topic, self._on_pose, qos)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, qos)
        self.pose_topic = pose_topic

    def _on_pose(self, msg) -> None:
        q, p = msg.pose.pose.orientation, msg.pose.pose.position
        R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        with self.cond:
            self.data.poses[stamp] = (R, np.array([p.x, p.y, p.z]))
            self.cond.notify_all()

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name != self.status_name:
                continue
            values = {kv.key: kv.value for kv in st.values}
            stamp = parse_stamp(values.get("stamp", ""))
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            with self.cond:
                if stamp is not None:
                    self.data.diags[stamp] = (level, {**values, "message": st.message})
                try:
                    self.data.dropped = max(self.data.dropped, int(values.get("queue_dropped", "0")))
                except ValueError:
                    pass
                self.cond.notify_all()

    def wait_for(self, pred, timeout: float) -> bool:
        with self.cond:
            return self.cond.wait_for(pred, timeout)

    def ready(self) -> bool:
        return (self.pub.get_subscription_count() > 0 and self.count_publishers(self.pose_topic) > 0
                and self.count_publishers("/diagnostics") > 0)


class _Spinner:
    """An executor spinning one node in a daemon thread until stop()."""

    def __init__(self, node: Node, context):
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(node)
        self.stop_evt = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        try:
            while not self.stop_evt.is_set():
                self.ex.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - context shut down under us
            pass

    def stop(self):
        self.stop_evt.set()
        self.thread.join(timeout=5)
        self.ex.shutdown(timeout_sec=1.0)


LOCAL_ONLY = ("queue_size", "max_input_age", "solve_timeout")  # in-process node only, never a running one


def node_parameters(method=None, robust=None, queue_size=None, max_input_age=None,
                    solve_timeout=None) -> list[Parameter]:
    given = {"method": method, "robust": robust, "queue_size": queue_size, "max_input_age": max_input_age,
             "solve_timeout": solve_timeout}
    return [Parameter(k, value=v) for k, v in given.items() if v is not None]


def run_replay(msgs, *, external=False, node_name="relpose", params=(), fast=True, rate=1.0,
               timeout=120.0, discovery_timeout=15.0, progress=None) -> Collected:
    """Publish msgs [(stamp_ns, cdr bytes)] in order; return what came back (see Collected)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = None
    spinners = []
    try:
        if not external:
            from relpose_ros.ros.node import RelPoseNode

            try:
                node = RelPoseNode(node_name, context=ctx, parameter_overrides=list(params))
            except Exception as exc:  # noqa: BLE001 - e.g. an invalid parameter value
                raise ReplayError(f"node refused its parameters: {exc}") from None
            spinners.append(_Spinner(node, ctx))
        col = Collector(node_name, len(msgs), "/relative_pose", context=ctx)
        spinners.append(_Spinner(col, ctx))
        if external and params:
            _set_remote_parameters(col, node_name, params, discovery_timeout)
        if not _poll(col.ready, discovery_timeout):
            raise ReplayError(f"no relpose node answered on /matches, /relative_pose, /diagnostics "
                              f"within {discovery_timeout:g} s (is it running? same ROS_DOMAIN_ID?)")
        _publish_all(col, msgs, fast, rate, timeout, progress)
        _wait_accounted(col, node, msgs, timeout)
        with col.cond:
            data = col.data
            if node is not None:
                data.dropped = max(data.dropped, node.stats().dropped)
        return data
    finally:
        for s in reversed(spinners):
            s.stop()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _poll(pred, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def _publish_all(col, msgs, fast, rate, timeout, progress):
    items = progress(msgs) if progress else msgs
    t0, s0 = time.monotonic(), msgs[0][0] if msgs else 0
    for stamp, raw in items:
        if not fast:
            delay = (stamp - s0) / 1e9 / rate - (time.monotonic() - t0)
            if delay > 0:
                time.sleep(delay)
        before = col.data.dropped
        col.pub.publish(raw)
        if fast:
            col.wait_for(lambda stamp=stamp, before=before: stamp in col.data.diags or col.data.dropped > before,
                         timeout)


def _wait_accounted(col, node, msgs, timeout):
    """Until every input has a diagnostic or is covered by the node's drop count."""
    stamps = [s for s, _ in msgs]

    def done():
        answered = sum(s in col.data.diags for s in stamps)
        dropped = col.data.dropped if node is None else max(col.data.dropped, node.stats().dropped)
        return answered + dropped >= len(stamps)

    col.wait_for(done, timeout)
    time.sleep(0.2)  # a pose published just before its diagnostic is delivered by now


def _set_remote_parameters(col, node_name, params, timeout):
    """--external: set method/robust on the running node through its parameter service."""
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(col, node_name)
    if not client.wait_for_services(timeout_sec=timeout):
        raise ReplayError(f"node {node_name!r} has no parameter services (not running?)")
    settable = [p for p in params if p.name not in LOCAL_ONLY]
    if not settable:
        return
    fut = client.set_parameters(settable)
    if not _poll(fut.done, timeout):
        raise ReplayError(f"setting parameters on {node_name!r} timed out")
    for p, r in zip(settable, fut.result().results):
        if not r.successful:
            raise ReplayError(f"node {node_name!r} refused {p.name}={p.value!r}: {r.reason}")
