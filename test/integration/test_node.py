"""relpose node on real rclpy + Fast DDS, no launch files.

In-process tests share one Context (its own ROS_DOMAIN_ID) between the node and a test node on one
executor, spun by the test with polling deadlines. Cross-process tests run .venv/bin/relpose_node.
Domain ids 10-29 and 65-69 (other engineers use other ranges); discovery restricted to localhost.
"""
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import PointCloud2

from msg_adapters.pointcloud import INT32
from msg_adapters.ros_messages import (DIAGNOSTIC_KEYS, ERROR, OK, WARN, cloud_from_matches,
                                       diagnostic_values)
from relpose_ros.core import solve_relative_pose
from relpose_ros.local.covariance import UNOBSERVABLE_VARIANCE
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.problem import subsample_indices
from relpose_ros.ros.node import RelPoseNode
from relpose_ros.ros.params import PARAMETERS
from relpose_ros.data.synthetic import make_instance
from relpose_ros.ros.worker import BoundedWorker
from ros_graph import RELIABLE, ContextGraph, graph_fixture

REPO = Path(__file__).resolve().parents[2]
NODE_EXE = Path(sys.executable).parent / "relpose_node"
TIMEOUT = 60.0  # generous: the machine is shared; every wait polls and returns early


@pytest.fixture(autouse=True)
def _localhost(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="module")
def inst():
    return make_instance(0, num_points=100, sigma_px=0.5)


def _params(**kw):
    return [Parameter(k, value=v) for k, v in kw.items()]


class Graph(ContextGraph):
    """One Context: optional RelPoseNode + a tester node publishing matches, collecting outputs."""

    def __init__(self, domain_id, node=True, solve_fn=None, **params):
        super().__init__(domain_id)
        self.node = None
        if node:
            self.node = self.add(RelPoseNode(context=self.ctx, solve_fn=solve_fn,
                                             parameter_overrides=_params(**params)))
        self.tester = self.add(rclpy.create_node("tester", context=self.ctx))
        qos = RELIABLE
        self.poses, self.diags = [], []
        self.pose_sub = self.tester.create_subscription(PoseWithCovarianceStamped, "relative_pose",
                                                        self.poses.append, qos)
        self.diag_sub = self.tester.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(m.status), qos)
        self.pub = self.tester.create_publisher(PointCloud2, "matches", qos)

    def spin_until(self, cond, timeout=TIMEOUT) -> bool:
        return super().spin_until(cond, timeout)

    def wait_connected(self) -> None:
        assert self.spin_until(lambda: self.pub.get_subscription_count() > 0
                               and self.pose_sub.get_publisher_count() > 0
                               and self.diag_sub.get_publisher_count() > 0), "no DDS match"

    def send(self, f1, f2, sec, weights=None, msg=None, frame_id="cam1") -> None:
        msg = msg or cloud_from_matches(f1, f2, weights)
        msg.header.stamp, msg.header.frame_id = Time(sec=sec, nanosec=123), frame_id
        self.pub.publish(msg)

    def certificates(self):
        return [d for d in self.diags if d.name.endswith(": certificate")]

    def states(self):
        return [d for d in self.diags if d.name.endswith(": state")]

    def diag(self, sec):
        return next((d for d in self.certificates() if diagnostic_values(d)["stamp"] == f"{sec}.000000123"),
                    None)

    def pose(self, sec):
        return next((p for p in self.poses if p.header.stamp.sec == sec), None)


graph_factory = graph_fixture(Graph)


def _held_solver():
    """(solve_fn, gate, started): an 8pt solve that blocks on gate once it has set started."""
    gate, started = threading.Event(), threading.Event()

    def held(f1, f2, **kw):
        started.set()
        gate.wait(TIMEOUT)
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})

    return held, gate, started


def _rotation(pose_msg) -> np.ndarray:
    o = pose_msg.pose.pose.orientation
    return Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()


# ------------------------------------------------------------------------------- 1. in-process
def test_in_process_certified_pose(graph_factory, inst):
    g = graph_factory(10)  # defaults: method auto, solver in a child process
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.pose(1) is not None and g.diag(1) is not None)
    pose, d = g.pose(1), g.diag(1)
    assert rotation_angle_deg(_rotation(pose), inst.R) < 0.5
    p = pose.pose.pose.position
    t = np.array([p.x, p.y, p.z])
    assert abs(np.linalg.norm(t) - 1) < 1e-9 and t @ inst.t > 0.95  # unit t, right sign
    assert pose.header.frame_id == "cam1" and pose.header.stamp.nanosec == 123
    C = np.array(pose.pose.covariance).reshape(6, 6)
    assert t @ C[:3, :3] @ t == pytest.approx(UNOBSERVABLE_VARIANCE, rel=1e-3)
    assert 0 < C[3:, 3:].diagonal().max() < 1e-4
    v = diagnostic_values(d)
    assert d.name == "relpose: certificate" and d.level == OK, d.message
    assert [kv.key for kv in d.values] == list(DIAGNOSTIC_KEYS)
    assert v["certified"] == "true" and v["status"] == "certified" and v["num_pairs"] == "100"
    assert float(v["gap"]) <= max(1e-9, 1e-6 * float(v["cost"]))
    assert g.node.wait_idle(TIMEOUT)
    s = g.node.stats()
    assert (s.received, s.published, s.accounted, s.pending) == (1, 1, 1, 0)


# ------------------------------------------------------------------------------- 3. bad input
def _bad_inputs(inst):
    f1, f2 = inst.f1[:20].copy(), inst.f2[:20].copy()

    def cloud(a=f1, b=f2, w=None):
        return cloud_from_matches(a, b, w)

    def with_nan(v):
        a = f1.copy()
        a[3, 1] = v
        return cloud(a)

    def zero():
        b = f2.copy()
        b[5] = 0
        return cloud(b=b)

    def missing():
        m = cloud()
        m.fields = [f for f in m.fields if f.name != "b1z"]
        return m

    def int_field():
        m = cloud()
        m.fields[3].datatype = INT32
        return m

    def width():
        m = cloud()
        m.width += 1
        return m

    def height():
        m = cloud()
        m.height = 2
        return m

    def truncated():
        m = cloud()
        m.data = bytes(m.data)[:-1]
        return m

    return [("missing field", missing, "missing fields"), ("wrong datatype", int_field, "datatype"),
            ("NaN", lambda: with_nan(np.nan), "NaN or inf"), ("inf", lambda: with_nan(np.inf), "NaN or inf"),
            ("zero vector", zero, "zero vectors"),
            ("N < min_pairs", lambda: cloud(f1[:5], f2[:5]), "min_pairs"),
            ("empty", lambda: cloud(f1[:0], f2[:0]), "min_pairs"), ("width mismatch", width, "row_step"),
            ("height mismatch", height, "bytes"), ("data size mismatch", truncated, "bytes"),
            ("negative weight", lambda: cloud(w=np.r_[-1.0, np.ones(19)]), "weights")]


def test_bad_inputs_error_diagnostics_and_node_keeps_serving(graph_factory, inst):
    g = graph_factory(11, method="8pt+eig", solver_process=False)
    g.wait_connected()
    bad = _bad_inputs(inst)
    for sec, (what, make, reason) in enumerate(bad, start=1):
        g.send(None, None, sec=sec, msg=make())
        assert g.spin_until(lambda sec=sec: g.diag(sec) is not None), what
        d = g.diag(sec)
        assert d.level == ERROR and reason in d.message, (what, d.message)
        assert diagnostic_values(d)["status"] == "invalid_input"
    assert g.poses == []
    g.send(inst.f1, inst.f2, sec=100)  # still serving: 8pt+eig is uncertified -> WARN, pose published
    assert g.spin_until(lambda: g.pose(100) is not None and g.diag(100) is not None)
    assert g.diag(100).level == WARN and len(g.poses) == 1
    assert g.node.wait_idle(TIMEOUT)
    s = g.node.stats()
    assert (s.received, s.rejected, s.published, s.accounted) == (len(bad) + 1, len(bad), 1, len(bad) + 1)


def test_solver_exception_is_reported_and_uncertified_withheld(graph_factory, inst):
    calls = []

    def flaky(f1, f2, **kw):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("boom")
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})

    g = graph_factory(12, solve_fn=flaky, publish_uncertified=False)
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.diag(1) is not None)
    assert g.diag(1).level == ERROR and "boom" in g.diag(1).message
    assert diagnostic_values(g.diag(1))["status"] == "solver_failure"
    g.send(inst.f1, inst.f2, sec=2)
    assert g.spin_until(lambda: g.diag(2) is not None)
    assert g.diag(2).level == WARN and diagnostic_values(g.diag(2))["status"] == "uncertified"
    assert g.node.wait_idle(TIMEOUT)
    assert g.poses == []  # publish_uncertified false: WARN diagnostic only
    s = g.node.stats()
    assert (s.received, s.failed, s.unpublished, s.published, s.accounted) == (2, 1, 1, 0, 2)


def test_pure_rotation_is_warn_with_unobservable_translation(graph_factory, inst):
    import dataclasses

    def pure(f1, f2, **kw):
        res = solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})
        return dataclasses.replace(res, status="pure_rotation", certified=False)

    g = graph_factory(15, solve_fn=pure)
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.pose(1) is not None and g.diag(1) is not None)
    assert g.diag(1).level == WARN and diagnostic_values(g.diag(1))["status"] == "pure_rotation"
    C = np.array(g.pose(1).pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(C[:3, :3], UNOBSERVABLE_VARIANCE * np.eye(3))
    assert 0 < C[3:, 3:].diagonal().max() < 1e-2


def test_focal_px_from_parameter_input_field_or_camera_info(graph_factory, inst):
    """The pixel thresholds' focal length: parameter > the input's focal_px field > camera_info."""
    from sensor_msgs.msg import CameraInfo

    seen = []

    def record(f1, f2, **kw):
        seen.append(kw["focal_px"])
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})

    g = graph_factory(18, solve_fn=record, camera_info_topic="camera_info")
    info_pub = g.tester.create_publisher(CameraInfo, "camera_info", QoSProfile(depth=1))
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)  # nothing known: angular default
    assert g.spin_until(lambda: g.diag(1) is not None)
    assert diagnostic_values(g.diag(1))["focal_px"] == "nan"
    info = CameraInfo(width=640, height=480, k=[500.0, 0, 320, 0, 520.0, 240, 0, 0, 1])
    assert g.spin_until(lambda: info_pub.get_subscription_count() > 0)
    info_pub.publish(info)
    assert g.spin_until(lambda: g.node._camera_focal is not None)
    g.send(inst.f1, inst.f2, sec=2)  # one at a time: the keep-newest queue would drop one
    assert g.spin_until(lambda: g.diag(2) is not None)
    g.send(None, None, sec=3, msg=cloud_from_matches(inst.f1, inst.f2, focal_px=517.0))
    assert g.spin_until(lambda: g.diag(3) is not None)
    g.node.set_parameters(_params(focal_px=600.0))
    g.send(None, None, sec=4, msg=cloud_from_matches(inst.f1, inst.f2, focal_px=517.0))
    assert g.spin_until(lambda: g.diag(4) is not None)
    assert seen == [None, pytest.approx(np.sqrt(500 * 520)), 517.0, 600.0]
    assert float(diagnostic_values(g.diag(3))["focal_px"]) == 517.0
    for sec, bad in ((5, np.nan), (6, -1.0)):  # a broken field is rejected, not defaulted
        g.send(None, None, sec=sec, msg=cloud_from_matches(inst.f1, inst.f2, focal_px=bad))
        assert g.spin_until(lambda sec=sec: g.diag(sec) is not None)
        assert g.diag(sec).level == ERROR and "focal_px" in g.diag(sec).message
    assert len(seen) == 4


# --------------------------------------------------------------------------- 4. responsiveness
def test_responsive_during_slow_solve_newest_kept_older_dropped(graph_factory, inst):
    gate, started, calls = threading.Event(), threading.Event(), []

    def slow(f1, f2, **kw):
        calls.append(len(f1))
        if len(calls) == 1:
            started.set()
            gate.wait(TIMEOUT)
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})

    g = graph_factory(13, solve_fn=slow, reference_frame="cam_ref", max_pairs=40)
    try:
        g.wait_connected()
        g.send(inst.f1, inst.f2, sec=1)
        assert g.spin_until(started.is_set)
        g.send(inst.f1, inst.f2, sec=2)
        assert g.spin_until(lambda: g.node.stats().received == 2)  # accepted while solving
        g.send(inst.f1, inst.f2, sec=3)
        assert g.spin_until(lambda: g.node.stats().received == 3 and g.node.stats().dropped == 1)
        assert g.poses == [] and not gate.is_set()
    finally:
        gate.set()
    assert g.spin_until(lambda: g.pose(3) is not None and g.diag(3) is not None)
    assert g.pose(1) is not None and g.pose(2) is None and g.diag(2) is None
    assert diagnostic_values(g.diag(3))["queue_dropped"] == "1"
    assert diagnostic_values(g.diag(3))["num_pairs"] == "40" and calls == [40, 40]
    assert g.pose(3).header.frame_id == "cam_ref"
    s = g.node.stats()
    assert (s.received, s.dropped, s.published, s.accounted) == (3, 1, 2, 3)


def test_solver_workers_solve_concurrently_every_input_answered(graph_factory, inst):
    """solver_workers 2 in-thread: a second input is solved while the first is still held."""
    gate, calls = threading.Event(), []
    both = threading.Barrier(2, timeout=TIMEOUT)

    def held(f1, f2, **kw):
        calls.append(threading.get_ident())
        both.wait()  # raises (-> ERROR diagnostic, no pose) unless two solves run at once
        gate.wait(TIMEOUT)
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt"})

    g = graph_factory(17, solve_fn=held, solver_workers=2)
    try:
        g.wait_connected()
        g.send(inst.f1, inst.f2, sec=1)
        assert g.spin_until(lambda: len(calls) == 1)
        g.send(inst.f1, inst.f2, sec=2)
        assert g.spin_until(lambda: len(calls) == 2)
        assert g.node.stats().pending == 2 and len(set(calls)) == 2
    finally:
        gate.set()
    assert g.spin_until(lambda: g.pose(1) is not None and g.pose(2) is not None)
    s = g.node.stats()
    assert (s.received, s.published, s.failed, s.dropped) == (2, 2, 0, 0)


def test_solver_workers_each_have_a_solver_child(graph_factory, inst):
    g = graph_factory(18, method="sdp", robust="none", solver_workers=2, solve_timeout=60.0)
    g.wait_connected()
    pids = {p.state().pid for p in g.node._solver_procs}
    assert len(pids) == 2
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.node.solver_state().busy_s is not None)  # the first child is solving
    g.send(inst.f1, inst.f2, sec=2)  # taken by the idle worker and its own child
    assert g.spin_until(lambda: all(g.pose(k) is not None and g.diag(k) is not None for k in (1, 2)),
                        timeout=3 * TIMEOUT)
    assert g.node._free_procs == []  # both children served a solve
    assert all(diagnostic_values(g.diag(k))["certified"] == "true" for k in (1, 2))
    s = g.node.stats()
    assert (s.received, s.published, s.dropped) == (2, 2, 0)
    idle = g.node._solver_procs[1].state().pid
    os.kill(idle, signal.SIGSTOP)  # an idle child that cannot answer is reported, whichever it is
    try:
        assert _poll(lambda: (g.node.solver_state().pid, g.node.solver_state().proc_state) == (idle, "T"))
    finally:
        os.kill(idle, signal.SIGCONT)


def test_worker_threads_take_items_concurrently():
    started = {1: threading.Event(), 2: threading.Event()}
    both = threading.Barrier(2, timeout=TIMEOUT)  # broken (error, item failed) unless 1 and 2 overlap
    gate, passed, done = threading.Event(), [], []

    def proc(x):
        if x in started:
            started[x].set()
            both.wait()
            passed.append(x)
            gate.wait(TIMEOUT)
        done.append(x)

    w = BoundedWorker(proc, queue_size=1, threads=2)
    w.start()
    w.submit(1)
    assert started[1].wait(TIMEOUT)  # taken by a thread: the queue is empty again
    w.submit(2)
    assert _poll(lambda: len(passed) == 2)  # both items in progress at once
    assert w.stats().pending == 2 and w.stats().threads == 2
    assert w.submit(3) and not w.submit(4)  # the queue still keeps only the newest
    gate.set()
    assert w.wait_idle(TIMEOUT) and w.stop()
    assert sorted(done) == [1, 2, 4]
    assert (w.stats().dropped, w.stats().failed) == (1, 0)


def test_burst_every_input_accounted(graph_factory, inst):
    """What the bag replay relies on: each input ends in a pose, a counted drop or an ERROR."""
    g = graph_factory(16, method="8pt", solver_process=False, qos_depth=30)  # depth >= burst
    g.wait_connected()
    bad = cloud_from_matches(inst.f1[:3], inst.f2[:3])
    for sec in range(1, 21):
        g.send(inst.f1, inst.f2, sec=sec, msg=bad if sec % 5 == 0 else None)
    g.send(inst.f1, inst.f2, sec=21)
    assert g.spin_until(lambda: g.pose(21) is not None)  # the newest input is never dropped
    assert g.node.wait_idle(TIMEOUT)
    s = g.node.stats()
    assert g.spin_until(lambda: len(g.certificates()) == s.received - s.dropped)  # one per input
    assert s.pending == 0 and s.received == s.accounted
    assert (s.received, s.dds_lost) == (21, 0)  # the history held the whole burst
    assert len(g.certificates()) + s.queue_dropped == 21
    assert sum(d.level == ERROR for d in g.certificates()) == s.rejected
    assert len(g.poses) == s.published and s.published + s.dropped + s.rejected == s.received


def test_inputs_lost_by_dds_are_counted_from_sequence_gaps(graph_factory, inst):
    """A burst larger than qos_depth while the executor cannot take: keep-last loses the oldest;
    the node counts them from the publisher's sequence numbers (dds_lost, in queue_dropped)."""
    g = graph_factory(67, method="8pt", robust="none", solver_process=False, qos_depth=5,
                      max_input_age=0.0)
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.diag(1) is not None)
    for sec in range(2, 32):  # not spinning: the node's reader history overflows
        g.send(inst.f1, inst.f2, sec=sec)
    assert g.spin_until(lambda: g.diag(31) is not None)
    assert g.node.wait_idle(TIMEOUT)
    s = g.node.stats()
    assert s.dds_lost > 0 and s.received + s.dds_lost == 31
    assert g.spin_until(lambda: len(g.certificates()) == s.answered)
    assert s.answered + s.queue_dropped == 31
    assert diagnostic_values(g.diag(31))["queue_dropped"] == str(s.queue_dropped)


def test_parameters_reach_the_solver_and_change_at_runtime(graph_factory, inst):
    seen = []

    def spy(f1, f2, **kw):
        seen.append(kw)
        return solve_relative_pose(f1, f2, **{**kw, "method": "8pt", "robust": None})

    g = graph_factory(17, solve_fn=spy, method="sdp", abs_tol=1e-8, rel_tol=1e-5, min_pairs=10)
    g.wait_connected()
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: g.diag(1) is not None)
    assert g.node.set_parameters(_params(robust="gnc", method="auto"))[0].successful
    g.send(inst.f1, inst.f2, sec=2)
    assert g.spin_until(lambda: g.diag(2) is not None)
    assert seen[0] == {"method": "sdp", "weights": None, "robust": "ransac", "abs_tol": 1e-8, "rel_tol": 1e-5,
                       "min_pairs": 10, "refine": "sampson", "focal_px": None, "threshold_px": 1.0}
    assert (seen[1]["robust"], seen[1]["method"]) == ("gnc", "auto")


# ------------------------------------------------------------------------------- parameters
def test_defaults_match_config_yaml():
    cfg = yaml.safe_load((REPO / "config" / "relpose.yaml").read_text())["/**"]["ros__parameters"]
    assert cfg == {k: v[0] for k, v in PARAMETERS.items()}


def test_parameter_descriptors_and_validation(graph_factory):
    g = graph_factory(14, solver_process=False)
    n = g.node
    assert n.get_parameter("method").value == "auto" and n.get_parameter("robust").value == "ransac"
    r = n.describe_parameter("min_pairs").integer_range[0]
    assert (r.from_value, r.to_value) == (5, 1_000_000)
    assert n.describe_parameter("rel_tol").floating_point_range[0].to_value == 1e-3
    assert n.describe_parameter("queue_size").read_only
    assert not n.set_parameters(_params(method="bogus"))[0].successful
    assert not n.set_parameters(_params(robust="maybe"))[0].successful
    assert not n.set_parameters(_params(min_pairs=2))[0].successful
    assert n.set_parameters(_params(method="8pt", robust="ransac"))[0].successful
    with pytest.raises(Exception):  # noqa: B017 - rclpy raises its own InvalidParameterValueException
        RelPoseNode("bad", context=g.ctx, parameter_overrides=_params(method="bogus"))


def test_subsample_indices_deterministic():
    assert subsample_indices(100, 0) is None and subsample_indices(100, 100) is None
    idx = subsample_indices(1000, 300)
    assert len(idx) == 300 and idx[0] == 0 and idx[-1] == 999 and np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(idx, subsample_indices(1000, 300))


# ---------------------------------------------------------------------------------- worker
def test_worker_keeps_newest_and_counts():
    gate, started, done = threading.Event(), threading.Event(), []

    def proc(x):
        started.set()
        gate.wait(TIMEOUT)
        done.append(x)

    w = BoundedWorker(proc, queue_size=1, on_drop=lambda x: done.append(("drop", x)))
    w.start()
    w.submit(1)
    assert started.wait(TIMEOUT)  # item 1 is being processed, the queue is empty
    assert w.submit(2) and not w.submit(3)
    gate.set()
    assert w.wait_idle(TIMEOUT)
    assert done == [("drop", 2), 1, 3] and w.stats().dropped == 1 and w.stats().processed == 2
    assert w.stop()


def test_worker_survives_exceptions_and_stop_discards():
    errors = []

    def proc(x):
        if x == "bad":
            raise RuntimeError(x)

    w = BoundedWorker(proc, queue_size=4, on_error=lambda item, e: errors.append(item))
    w.start()
    w.submit("bad")
    w.submit("good")
    assert w.wait_idle(TIMEOUT) and errors == ["bad"]
    s = w.stats()
    assert (s.submitted, s.processed, s.failed, s.pending) == (2, 2, 1, 0)
    assert w.stop()
    assert not w.submit("late") and w.stats().dropped == 1


def test_worker_starts_the_next_item_before_completing_the_previous():
    """Two-stage items: the next queued item is started before the previous one's completion, and
    completions run in the order the items were taken."""
    log, gate = [], threading.Event()

    def proc(x):
        log.append(("start", x))
        if x == 1:
            gate.wait(TIMEOUT)  # hold the thread so that 2 and 3 are queued meanwhile
        if x == "bad":
            raise RuntimeError(x)
        return lambda: log.append(("done", x))

    w = BoundedWorker(proc, queue_size=2)
    w.start()
    w.submit(1)
    assert _poll(lambda: log == [("start", 1)])
    w.submit(2)
    w.submit("bad")
    gate.set()
    assert w.wait_idle(TIMEOUT)
    assert log == [("start", 1), ("start", 2), ("done", 1), ("start", "bad"), ("done", 2)]
    s = w.stats()
    assert (s.processed, s.failed, s.pending) == (3, 1, 0)
    w.submit(4)  # alone in the queue: started, then completed at once (nothing to start before)
    assert w.wait_idle(TIMEOUT) and log[-2:] == [("start", 4), ("done", 4)] and w.stop()


def _poll(cond, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.01)
    return bool(cond())


# ------------------------------------------------------------------------------ 2. cross-process
def _session_pids(sid):
    pids = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and int((p / "stat").read_text().rsplit(")", 1)[1].split()[3]) == sid:
                pids.append(int(p.name))
        except (OSError, IndexError, ValueError):
            pass
    return pids


def _start_node(domain_id, tmp_path, *ros_args):
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
    out, err = open(tmp_path / "out.log", "w+"), open(tmp_path / "err.log", "w+")
    cmd = [str(NODE_EXE), "--ros-args", *ros_args]
    return subprocess.Popen(cmd, env=env, stdout=out, stderr=err, start_new_session=True), out, err


def _logs_after(proc, out, err) -> str:
    """Kill the node process if it still runs; then its stdout + stderr."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    out.seek(0), err.seek(0)
    return out.read() + err.read()


@pytest.mark.parametrize("sig,domain_id", [(signal.SIGINT, 20), (signal.SIGTERM, 21)])
def test_cross_process_pose_then_clean_exit(graph_factory, inst, tmp_path, sig, domain_id):
    proc, out, err = _start_node(domain_id, tmp_path, "-p", "method:=8pt+eig")
    try:
        g = graph_factory(domain_id, node=False)
        g.wait_connected()
        sec = 0
        while g.pose(sec) is None or g.diag(sec) is None:  # resend until discovery has settled
            sec += 1
            assert sec < 20 and proc.poll() is None, "no pose from relpose_node"
            g.send(inst.f1, inst.f2, sec=sec)
            g.spin_until(lambda sec=sec: g.pose(sec) is not None and g.diag(sec) is not None, timeout=3.0)
        assert rotation_angle_deg(_rotation(g.pose(sec)), inst.R) < 0.5
        assert g.diag(sec).name == "relpose: certificate"
        g.send(inst.f1, inst.f2, sec=sec + 1)  # possibly still in flight when the signal lands
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # like Ctrl-C: the whole process group, solver child included
        else:
            proc.send_signal(sig)
        rc = proc.wait(TIMEOUT)
    finally:
        logs = _logs_after(proc, out, err)
    assert rc == 0, logs
    assert "Traceback" not in logs and "ready" in logs
    assert _poll(lambda: not _session_pids(proc.pid)), "solver child process left behind"


def test_cross_process_bad_parameter_exits_1_without_traceback(tmp_path):
    proc, out, err = _start_node(22, tmp_path, "-p", "method:=bogus")
    rc = proc.wait(TIMEOUT)
    err.seek(0)
    text = err.read()
    assert rc == 1 and "method must be one of" in text and "Traceback" not in text


def test_process_solver_reraises_and_restarts_after_crash(inst):
    from relpose_ros.ros.solver_process import ProcessSolver

    ps = ProcessSolver()
    try:
        assert ps(inst.f1, inst.f2, method="8pt").R is not None
        with pytest.raises(ValueError):
            ps(inst.f1[:3], inst.f2, method="8pt")
        old = ps.state()
        os.kill(old.pid, signal.SIGKILL)
        assert _poll(lambda: _zombie_or_gone(old.pid))
        assert ps(inst.f1, inst.f2, method="8pt").R is not None  # the warm spare
        new = ps.state()
        assert new.pid == old.spare_pid and (new.respawns, new.crashes, new.timeouts) == (1, 1, 0)
    finally:
        ps.close()


def test_process_solver_pipelined_calls_answer_in_order(inst):
    """Calls submitted behind one in progress come back in order, each with its own input's result."""
    from relpose_ros.ros.solver_process import ProcessSolver

    ps = ProcessSolver()
    try:
        sizes = [100, 60, 9, 0, 80]  # 0: mismatched shapes, a ValueError; the calls behind it unaffected
        calls = [ps.submit(inst.f1[:n or 3], inst.f2[:n or None], method="8pt", timeout=TIMEOUT) for n in sizes]
        for n, call in zip(sizes, calls):
            if n == 0:
                with pytest.raises(ValueError):
                    call.result()
            else:
                res = call.result()
                assert res.num_pairs == n
                np.testing.assert_allclose(res.R, solve_relative_pose(inst.f1[:n], inst.f2[:n], method="8pt").R,
                                           atol=1e-12)
        assert ps.state().busy_s is None
    finally:
        ps.close()


def test_process_solver_skips_a_call_the_child_reaches_after_its_stale_at(inst):
    """A call queued behind a long solve is not solved when the child gets to it after stale_at."""
    from relpose_ros.ros.solver_process import InputStale, ProcessSolver

    ps = ProcessSolver()
    try:
        assert ps.wait_ready()
        slow = ps.submit(inst.f1, inst.f2, method="sdp", robust=None, timeout=TIMEOUT)
        stale = ps.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT, stale_at=time.monotonic() + 0.01)
        fresh = ps.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT, stale_at=time.monotonic() + 3600)
        assert slow.result().R is not None
        with pytest.raises(InputStale):
            stale.result()
        assert fresh.result().R is not None and ps.state().crashes == 0
    finally:
        ps.close()


def test_process_solver_crash_and_timeout_with_calls_queued(inst):
    """A call queued behind one that kills or hangs the child is re-sent to the replacement and
    answered; the hung call gets SolverTimeout, the crashed one its retry."""
    from relpose_ros.ros.solver_process import ProcessSolver, SolverTimeout

    ps = ProcessSolver()
    try:
        assert ps.wait_ready()
        first = ps.submit(inst.f1, inst.f2, method="sdp", robust=None, timeout=TIMEOUT)
        queued = ps.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT)
        old = ps.state()
        os.kill(old.pid, signal.SIGKILL)
        assert first.result().R is not None and queued.result().R is not None  # retried / re-sent
        st = ps.state()
        assert st.pid == old.spare_pid and (st.crashes, st.timeouts) == (1, 0)

        hung = ps.submit(inst.f1, inst.f2, method="sdp", robust=None, timeout=1.0)
        queued = ps.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT)
        pid = ps.state().pid
        os.kill(pid, signal.SIGSTOP)
        with pytest.raises(SolverTimeout):
            hung.result()
        assert queued.result().R is not None and ps.state().pid != pid and ps.timeouts == 1
        assert _poll(lambda: _zombie_or_gone(pid))
    finally:
        ps.close()


class _ExitOnLoad:
    """Unpickled in the solver child, it ends the child (a deterministic crash mid-call)."""

    def __reduce__(self):
        return os._exit, (3,)


def test_process_solver_late_result_and_crash_retry_deadlines(inst):
    """A reply that came in time is taken even when result() is called after the deadline; a crash
    retry is not charged the replacement's start-up (spare=False: ~1-2 s, beyond the 0.5 s timeout),
    so a call that crashes every child fails as a crash, not a timeout; the call behind it is answered."""
    from relpose_ros.ros.solver_process import ProcessSolver, SolverProcessError, SolverTimeout

    ps = ProcessSolver(spare=False)
    try:
        a = ps.submit(inst.f1, inst.f2, method="8pt", timeout=0.5)
        b = ps.submit(inst.f1, inst.f2, method="8pt", timeout=0.5)
        assert a.result().R is not None
        time.sleep(1.0)
        assert b.result().R is not None and ps.state().timeouts == 0
        crash = ps.submit(_ExitOnLoad(), inst.f2, timeout=0.5)
        behind = ps.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT)
        with pytest.raises(SolverProcessError) as err:
            crash.result()
        assert not isinstance(err.value, SolverTimeout), err.value
        assert behind.result().R is not None
        st = ps.state()
        assert (st.crashes, st.timeouts) == (2, 0)
    finally:
        ps.close()


def test_process_solver_close_leaves_pending_calls_closed_and_pipes_alone(inst, monkeypatch):
    """After close(), a pending call raises SolverClosed without touching pipe fds that a new solver
    may have reused; an undecodable reply fails its own call only."""
    from relpose_ros.ros import solver_process
    from relpose_ros.ros.solver_process import ProcessSolver, SolverClosed, SolverProcessError

    ps = ProcessSolver(spare=False)
    assert ps.wait_ready()
    pending = ps.submit(inst.f1, inst.f2, method="sdp", robust=None, timeout=TIMEOUT)
    ps.close()
    ps2 = ProcessSolver(spare=False)  # may get the closed pipes' fd numbers
    try:
        with pytest.raises(SolverClosed):
            pending.result()
        assert ps2.wait_ready() and ps2.state().crashes == 0
        first, second = (ps2.submit(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT) for _ in range(2))
        loads, calls = pickle.loads, []

        def flaky_loads(data):  # the first reply does not unpickle (as an odd exception class would not)
            calls.append(1)
            if len(calls) == 1:
                raise TypeError("__init__() missing 1 required positional argument")
            return loads(data)

        monkeypatch.setattr(solver_process.pickle, "loads", flaky_loads)
        with pytest.raises(SolverProcessError, match="undecodable reply"):
            first.result()
        assert second.result().R is not None and ps2.state().crashes == 0
    finally:
        ps2.close()


def _zombie_or_gone(pid) -> bool:
    from relpose_ros.ros.solver_process import proc_state

    return proc_state(pid) in ("Z", "?")


def _stop_during_solve(ps, box) -> int:
    """SIGSTOP the child as soon as a call is in progress; returns its pid."""
    assert _poll(lambda: ps.state().busy_s is not None or box, timeout=TIMEOUT)
    pid = ps.state().pid
    try:
        os.kill(pid, signal.SIGSTOP)
    except ProcessLookupError:
        pass
    return pid


def _solve_in_thread(ps, inst, **kw):
    box = []

    def run():
        try:
            box.append(ps.solve(inst.f1, inst.f2, **kw))
        except Exception as exc:  # noqa: BLE001 - the test inspects it
            box.append(exc)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th, box


def test_process_solver_watchdog_kills_a_stopped_child_and_the_spare_answers(inst):
    from relpose_ros.ros.solver_process import ProcessSolver, SolverTimeout

    ps = ProcessSolver()
    try:
        assert ps.wait_ready()
        th, box = _solve_in_thread(ps, inst, method="sdp", robust=None, timeout=1.0)
        pid = _stop_during_solve(ps, box)
        th.join(TIMEOUT)
        assert isinstance(box[0], SolverTimeout), box
        assert _poll(lambda: _zombie_or_gone(pid))  # killed although stopped
        assert ps.solve(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT).R is not None
        st = ps.state()
        assert st.pid != pid and st.timeouts == 1 and st.spare_pid is not None
    finally:
        ps.close()


def test_process_solver_replaces_a_stopped_idle_child_without_waiting(inst):
    from relpose_ros.ros.solver_process import ProcessSolver

    ps = ProcessSolver()
    try:
        assert ps.wait_ready()
        pid = ps.state().pid
        os.kill(pid, signal.SIGSTOP)
        assert _poll(lambda: ps.state().proc_state == "T")
        assert ps.solve(inst.f1, inst.f2, method="8pt", timeout=TIMEOUT).R is not None
        st = ps.state()
        assert st.pid != pid and (st.timeouts, st.crashes) == (0, 1)
    finally:
        ps.close()


def test_process_solver_close_does_not_wait_for_a_hung_call(inst):
    from relpose_ros.ros.solver_process import ProcessSolver, SolverClosed

    ps = ProcessSolver()
    assert ps.wait_ready()
    th, box = _solve_in_thread(ps, inst, method="sdp", robust=None, timeout=3600.0)
    pid = _stop_during_solve(ps, box)
    ps.close()  # the call holds the call lock and waits on the stopped child; close must not
    th.join(TIMEOUT)
    assert not th.is_alive() and isinstance(box[0], SolverClosed), box
    assert _poll(lambda: _zombie_or_gone(pid))


# --------------------------------------------------------------------- watchdog, state, staleness
def test_node_watchdog_solver_timeout_then_serves(graph_factory, inst):
    g = graph_factory(66, method="sdp", robust="none", solve_timeout=1.0, state_period=0.2)
    g.wait_connected()
    ps = g.node._solver_procs[0]
    g.send(inst.f1, inst.f2, sec=1)
    assert g.spin_until(lambda: ps.state().busy_s is not None or g.diag(1) is not None)
    if g.diag(1) is None:
        os.kill(ps.state().pid, signal.SIGSTOP)
    assert g.spin_until(lambda: g.diag(1) is not None)
    d = g.diag(1)
    assert d.level == ERROR and diagnostic_values(d)["status"] == "solver_timeout", d.message
    assert g.pose(1) is None
    assert g.node.set_parameters(_params(method="8pt"))[0].successful
    g.send(inst.f1, inst.f2, sec=2)
    assert g.spin_until(lambda: g.pose(2) is not None and g.diag(2) is not None)
    s = g.node.stats()
    assert (s.timeouts, s.failed, s.published) == (1, 1, 1)
    assert g.spin_until(lambda: any(diagnostic_values(st)["timeouts"] == "1" for st in g.states()))


def test_state_diagnostic_is_periodic_and_reports_a_stuck_solve(graph_factory, inst):
    from relpose_ros.ros.node_state import STATE_KEYS

    stuck, gate, started = _held_solver()
    g = graph_factory(68, solve_fn=stuck, state_period=0.1, solve_timeout=0.2)
    try:
        assert g.spin_until(lambda: len(g.states()) >= 5)  # no input at all
        st = g.states()[-1]
        assert st.name == "relpose: state" and st.level == OK
        assert [kv.key for kv in st.values] == list(STATE_KEYS)
        assert diagnostic_values(st)["received"] == "0" and diagnostic_values(st)["solver_pid"] == "in-thread"
        g.wait_connected()
        g.send(inst.f1, inst.f2, sec=1)
        assert g.spin_until(started.is_set)
        n = len(g.states())
        assert g.spin_until(lambda: len(g.states()) >= n + 5)  # still reported while the solve hangs
        late = g.states()[-1]
        assert late.level == ERROR and "solve running" in late.message
        assert float(diagnostic_values(late)["busy_s"]) > 0.2
    finally:
        gate.set()
    assert g.spin_until(lambda: g.diag(1) is not None)


def test_stale_inputs_are_dropped_and_counted(graph_factory, inst):
    slow, gate, started = _held_solver()
    g = graph_factory(69, solve_fn=slow, max_input_age=0.3)
    g.wait_connected()
    try:
        g.send(inst.f1, inst.f2, sec=1)
        assert g.spin_until(started.is_set)
        g.send(inst.f1, inst.f2, sec=2)  # queued behind the slow solve
        assert g.spin_until(lambda: g.node.stats().received == 2)
        g.spin_until(lambda: False, timeout=0.6)
    finally:
        gate.set()
    assert g.node.wait_idle(TIMEOUT)
    s = g.node.stats()
    assert (s.stale, s.published, s.accounted) == (1, 1, 2)  # 1 answered however slow, 2 too old
    g.send(inst.f1, inst.f2, sec=3)
    assert g.spin_until(lambda: g.pose(3) is not None and g.diag(3) is not None)
    assert g.pose(1) is not None and g.diag(2) is None and g.pose(2) is None
    assert diagnostic_values(g.diag(3))["queue_dropped"] == "1"


def _children(pid):
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_cross_process_sigterm_with_a_stopped_solver_child(graph_factory, inst, tmp_path):
    proc, out, err = _start_node(65, tmp_path, "-p", "method:=sdp", "-p", "robust:=none", "-p",
                                 "solve_timeout:=60.0")
    try:
        g = graph_factory(65, node=False)
        g.wait_connected()
        sec, end = 0, time.monotonic() + 3 * TIMEOUT
        while g.diag(sec) is None:  # resend until discovery has settled (SDP solves: slow when loaded)
            sec += 1
            if time.monotonic() > end or proc.poll() is not None:
                err.seek(0)
                raise AssertionError(f"no answer from relpose_node: {err.read()[-2000:]}")
            g.send(inst.f1, inst.f2, sec=sec)
            g.spin_until(lambda sec=sec: g.diag(sec) is not None, timeout=10.0)
        kids = _children(proc.pid)
        assert kids  # the solver child (and its warm spare)
        g.send(inst.f1, inst.f2, sec=sec + 1)
        g.spin_until(lambda: False, timeout=0.1)
        for k in kids:
            os.kill(k, signal.SIGSTOP)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(TIMEOUT)
        elapsed = time.monotonic() - t0
    finally:
        logs = _logs_after(proc, out, err)
    assert rc == 0 and "Traceback" not in logs, logs
    assert elapsed < 10.0  # bounded (the bench prints the figure); it used to hang for good
    assert _poll(lambda: not _session_pids(proc.pid)), "solver child process left behind"
