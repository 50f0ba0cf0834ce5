"""Camera path on real rclpy + Fast DDS, no launch files: driver-like Image + CameraInfo publishers
(rendered synthetic images, relpose_ros.data.render) -> relpose_frontend -> relpose_node -> poses,
scored against the exact ground truth; bad input -> ERROR diagnostics, nothing published.

Domain ids 85-89; discovery restricted to localhost.
"""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.parameter import Parameter
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, TimeReference

from msg_adapters.camera_info import camera_info_parts
from msg_adapters.image import pack_image
from msg_adapters.ros_messages import ERROR, OK, focal_px_from_cloud, diagnostic_values, matches_from_cloud
from relpose_ros.data import render
from relpose_ros.frontend.camera import CameraModel
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.ros.frontend_node import REFERENCE_TOPIC, FrontendNode
from relpose_ros.ros.node import RelPoseNode
from ros_graph import RELIABLE, ContextGraph, graph_fixture

TIMEOUT = 120.0  # generous: shared machine; every wait polls and returns early
FRONTEND_EXE = Path(sys.executable).parent / "relpose_frontend"


@pytest.fixture(autouse=True)
def _localhost(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="module")
def sequence():
    cam = render.default_camera()
    return cam, render.render_sequence(21, cam)


@pytest.fixture(scope="module")
def small():
    """Two 160x120 frames 0.2 m apart (fast for the bad-input cases)."""
    K = np.array([[125.0, 0, 79.5], [0, 125.0, 59.5], [0, 0, 1]])
    cam = CameraModel(K, np.array([-0.1, 0.01, 0, 0, 0]), "plumb_bob", 160, 120)
    r = render.Renderer(render.random_scene(3), cam)
    return cam, [r.render(np.eye(3), np.array([0.0, 0.0, z]), 1.0) for z in (0.0, 0.2, 0.4)]


def _image_msg(gray, stamp, encoding="rgb8", frame_id="cam"):
    p = pack_image(render.encode_gray(gray, encoding), encoding)
    return Image(header=_header(stamp, frame_id), height=p["height"], width=p["width"], encoding=encoding,
                 is_bigendian=p["is_bigendian"], step=p["step"], data=p["data"])


def _info_msg(cam, stamp, K=None, width=None, frame_id="cam"):
    p = camera_info_parts(cam.K if K is None else K, cam.D, cam.model, width or cam.width, cam.height)
    return CameraInfo(header=_header(stamp, frame_id), width=p["width"], height=p["height"],
                      distortion_model=p["distortion_model"], d=p["d"].tolist(), k=p["k"], r=p["r"], p=p["p"])


def _header(stamp_ns, frame_id):
    from std_msgs.msg import Header
    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame_id)


def _ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec


class Graph(ContextGraph):
    """One Context: FrontendNode (+ optional RelPoseNode) and a driver-like tester node."""

    spin_step = 0.02

    def __init__(self, domain_id, relpose=True, **params):
        super().__init__(domain_id)
        params = {"reliable_input": True, "queue_size": 100, **params}
        self.frontend = self.add(FrontendNode(context=self.ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()]))
        if relpose:
            # every input answered: no staleness limit, and a deadline above auto's SDP fallback,
            # which some rendered frames need at the pixel threshold (about 2 s on ~1100 pairs)
            self.add(RelPoseNode(context=self.ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in (("qos_depth", 100), ("queue_size", 100),
                                                   ("max_input_age", 0.0), ("solve_timeout", 30.0))]))
        self.tester = self.add(rclpy.create_node("driver", context=self.ctx))
        qos = RELIABLE
        self.poses, self.diags, self.clouds, self.refs = [], [], [], []
        t = self.tester
        self.subs = [t.create_subscription(PoseWithCovarianceStamped, "relative_pose", self.poses.append, qos),
                     t.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(m.status), qos),
                     t.create_subscription(PointCloud2, "matches", self.clouds.append, qos),
                     t.create_subscription(TimeReference, REFERENCE_TOPIC, self.refs.append, qos)]
        self.image_pub = t.create_publisher(Image, "image", qos)
        self.info_pub = t.create_publisher(CameraInfo, "camera_info", qos)

    def spin_until(self, cond, timeout=TIMEOUT) -> bool:
        return super().spin_until(cond, timeout)

    def wait_connected(self):
        assert self.spin_until(lambda: self.image_pub.get_subscription_count() > 0
                               and self.info_pub.get_subscription_count() > 0
                               and all(s.get_publisher_count() > 0 for s in self.subs[1:])), "no DDS match"

    def frontend_diags(self, level=None):
        return [d for d in self.diags if d.name.endswith(": frontend") and (level is None or d.level == level)]



graph_factory = graph_fixture(Graph)


def _rotation(pose):
    o = pose.pose.pose.orientation
    return Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()


# ------------------------------------------------------------------------ camera -> poses, scored
def test_camera_to_certified_poses(graph_factory, sequence):
    cam, frames = sequence
    g = graph_factory(85)
    g.wait_connected()
    period = 0.2  # a 5 Hz driver: image and camera_info with the same stamp, published in turn
    for k, f in enumerate(frames):
        g.image_pub.publish(_image_msg(f.image, f.stamp_ns, "rgb8" if k % 2 else "bgr8"))
        g.info_pub.publish(_info_msg(cam, f.stamp_ns))
        g.spin_until(lambda: False, timeout=period)
    n = len(frames)
    relpose = g.nodes[1]
    assert g.spin_until(lambda: g.frontend.stats().images == n and g.frontend.stats().pending == 0
                        and g.frontend.stats().accounted == n)
    st = g.frontend.stats()
    assert st.rejected == 0 and st.no_reference == 1  # the first frame is the first reference
    assert g.spin_until(lambda: len(g.clouds) == st.published and len(g.refs) == st.published
                        and relpose.stats().received == st.published and relpose.stats().pending == 0)
    assert g.spin_until(lambda: len(g.poses) == relpose.stats().published)
    rs = relpose.stats()
    assert rs.accounted == rs.received == st.published  # every frame answered or counted
    assert rs.published >= n - 3  # and nearly all of them posed
    T = {f.stamp_ns: f.T_wc for f in frames}
    ref_of = {_ns(r.header.stamp): _ns(r.time_ref) for r in g.refs}
    errs = []
    for p in g.poses:
        cur = _ns(p.header.stamp)
        T12 = np.linalg.inv(T[ref_of[cur]]) @ T[cur]
        assert p.header.frame_id == "cam"
        errs.append(rotation_angle_deg(_rotation(p), T12[:3, :3]))
    print(f"\nrotation error deg: median {np.median(errs):.4f} max {np.max(errs):.4f} over {len(errs)} poses")
    assert np.median(errs) <= 0.1
    cloud = g.clouds[0]
    f1, f2, w = matches_from_cloud(cloud)
    assert len(f1) > 100 and w is not None and np.isclose(np.median(w), 1.0)
    assert focal_px_from_cloud(cloud) == pytest.approx(cam.focal_px)
    assert ref_of[_ns(cloud.header.stamp)] == frames[0].stamp_ns and _ns(cloud.header.stamp) == frames[1].stamp_ns
    ok = [d for d in g.frontend_diags(OK)]
    assert len(ok) == st.published and all(int(diagnostic_values(d)["num_matches"]) > 100 for d in ok)


# -------------------------------------------------------------------------------- bad input cases
BAD = {
    "encoding": ("unsupported encoding 'yuv422'", lambda cam, img, s: (
        _bad_encoding(_image_msg(img, s, "mono8")), _info_msg(cam, s))),
    "missing_camera_info": ("missing camera_info", lambda cam, img, s: (_image_msg(img, s), None)),
    "k_zeros": ("K is all zeros", lambda cam, img, s: (_image_msg(img, s), _info_msg(cam, s, K=np.zeros((3, 3))))),
    "size_mismatch": ("does not match camera_info size 320x120", lambda cam, img, s: (
        _image_msg(img, s), _info_msg(cam, s, width=320))),
    "unsynchronised": ("unsynchronised stamps", lambda cam, img, s: (
        _image_msg(img, s), _info_msg(cam, s + 500_000_000))),
}


def _bad_encoding(msg):
    msg.encoding = "yuv422"
    return msg


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_error_diagnostic_nothing_published(graph_factory, small, case):
    cam, imgs = small
    want, make = BAD[case]
    g = graph_factory(86, relpose=False, sync_timeout_s=0.5)
    g.wait_connected()
    s0 = 1_000 * 10**9
    bad_img, bad_info = make(cam, imgs[0], s0)  # first, so that no camera_info has been seen before
    g.image_pub.publish(bad_img)
    if bad_info is not None:
        g.info_pub.publish(bad_info)
    assert g.spin_until(lambda: len(g.frontend_diags(ERROR)) > 0 and g.frontend.stats().pending == 0)
    for k in (1, 2):  # then good frames: the node keeps running
        g.image_pub.publish(_image_msg(imgs[k], s0 + k * 10**8))
        g.info_pub.publish(_info_msg(cam, s0 + k * 10**8))
        g.spin_until(lambda: False, timeout=0.1)
    assert g.spin_until(lambda: g.frontend.stats().accounted == 3 and g.frontend.stats().pending == 0), \
        g.frontend.stats()
    errors = g.frontend_diags(ERROR)
    assert len(errors) == 1 and want in errors[0].message, [e.message for e in errors]
    assert diagnostic_values(errors[0])["stamp"] == "1000.000000000"
    st = g.frontend.stats()
    assert st.rejected == 1 and st.no_reference == 1 and st.published == 1
    assert g.spin_until(lambda: len(g.clouds) == 1)
    g.spin_until(lambda: False, timeout=0.3)
    assert len(g.clouds) == 1 and _ns(g.clouds[0].header.stamp) == s0 + 2 * 10**8  # the bad frame: nothing
    assert _ns(g.refs[0].time_ref) == s0 + 10**8


# --------------------------------------------------------------------------------- console script
def test_console_script_starts_and_stops_cleanly():
    env = {**os.environ, "ROS_DOMAIN_ID": "87", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    p = subprocess.Popen([str(FRONTEND_EXE), "--ros-args", "-p", "detector:=orb"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(p.stdout), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 90
        while not any("ready: detector=orb" in ln for ln in lines) and time.monotonic() < end and p.poll() is None:
            time.sleep(0.1)
        assert p.poll() is None and any("ready: detector=orb" in ln for ln in lines), "".join(lines)
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=30) == 0
        reader.join(10)
        assert "Traceback" not in "".join(lines)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_console_script_bad_parameter_exits_1():
    env = {**os.environ, "ROS_DOMAIN_ID": "87", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    p = subprocess.run([str(FRONTEND_EXE), "--ros-args", "-p", "detector:=akaze"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "unknown detector 'akaze'" in p.stderr and "Traceback" not in p.stderr
