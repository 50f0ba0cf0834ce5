"""msg_adapters (pure conversions), the node's covariance selection and status levels: no ROS graph."""
import dataclasses
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import PointCloud2, PointField

from msg_adapters.pointcloud import BEARING_FIELDS, FLOAT32, FLOAT64, INT32, pack_matches, unpack_matches
from msg_adapters.ros_messages import (DIAGNOSTIC_KEYS, ERROR, OK, WARN, cloud_from_matches,
                                       diagnostic_error, diagnostic_from_result, diagnostic_values,
                                       matches_from_cloud, pose_from_result, quaternion_xyzw)
from relpose_ros.result import STATUSES
from relpose_ros.ros.pose_covariance import pose_covariance
from relpose_ros.ros.status_levels import level_for_status
from relpose_ros.core import solve_relative_pose
from relpose_ros.local.covariance import (UNOBSERVABLE_VARIANCE, epipolar_jacobian, relative_pose_covariance,
                                    rotation_only_covariance, tangent_basis)
from relpose_ros.geometry.so3 import exp_so3, log_so3
from relpose_ros.data.synthetic import add_pixel_noise, make_instance


@pytest.fixture(scope="module")
def inst():
    return make_instance(0, num_points=100)


@pytest.fixture(scope="module")
def result(inst):
    return solve_relative_pose(inst.f1, inst.f2, method="8pt+eig")


# ------------------------------------------------------------------------------------ PointCloud2
@pytest.mark.parametrize("datatype", [FLOAT64, FLOAT32])
@pytest.mark.parametrize("with_weights", [False, True])
def test_cloud_roundtrip(inst, datatype, with_weights):
    w = np.linspace(0.5, 2.0, len(inst.f1)) if with_weights else None
    msg = cloud_from_matches(inst.f1, inst.f2, w, stamp=Time(sec=3, nanosec=4), frame_id="cam1",
                             datatype=datatype)
    assert (msg.height, msg.width) == (1, len(inst.f1))
    assert (msg.header.stamp.sec, msg.header.frame_id) == (3, "cam1")
    assert [f.name for f in msg.fields][:6] == list(BEARING_FIELDS)
    f1, f2, w2 = matches_from_cloud(msg)
    tol = 1e-6 if datatype == FLOAT32 else 0.0
    np.testing.assert_allclose(f1, inst.f1, atol=tol)
    np.testing.assert_allclose(f2, inst.f2, atol=tol)
    assert (w2 is None) == (w is None)
    if w is not None:
        np.testing.assert_allclose(w2, w, atol=tol)


def _custom_cloud(f1, f2, big_endian: bool, pad_point=12, pad_row=8, dtype=FLOAT64):
    """Shuffled field offsets, padding inside points and rows, chosen endianness."""
    size = 8 if dtype == FLOAT64 else 4
    order = list(reversed(BEARING_FIELDS))  # b2z first
    offsets = {n: pad_point // 2 + i * size for i, n in enumerate(order)}
    point_step = 6 * size + pad_point
    row_step = point_step * len(f1) + pad_row
    fmt = (">" if big_endian else "<") + ("d" if dtype == FLOAT64 else "f")
    data = bytearray(row_step)
    for i in range(len(f1)):
        vals = dict(zip(BEARING_FIELDS, list(f1[i]) + list(f2[i])))
        for n, off in offsets.items():
            struct.pack_into(fmt, data, i * point_step + off, vals[n])
    msg = PointCloud2(height=1, width=len(f1), point_step=point_step, row_step=row_step,
                      is_bigendian=big_endian, data=bytes(data))
    msg.fields = [PointField(name=n, offset=o, datatype=dtype, count=1) for n, o in offsets.items()]
    return msg


@pytest.mark.parametrize("big_endian", [False, True])
def test_unpack_honours_layout(inst, big_endian):
    f1, f2, w = matches_from_cloud(_custom_cloud(inst.f1[:20], inst.f2[:20], big_endian))
    np.testing.assert_array_equal(f1, inst.f1[:20])
    np.testing.assert_array_equal(f2, inst.f2[:20])
    assert w is None


def _broken(inst, what):
    msg = cloud_from_matches(inst.f1[:20], inst.f2[:20])
    if what == "missing field":
        msg.fields = [f for f in msg.fields if f.name != "b2y"]
    elif what == "int datatype":
        msg.fields[0].datatype = INT32
    elif what == "count":
        msg.fields[1].count = 2
    elif what == "offset":
        msg.fields[5].offset = msg.point_step - 4
    elif what == "short data":
        msg.data = bytes(msg.data)[:-8]
    elif what == "long data":
        msg.data = bytes(msg.data) + b"\0" * 8
    elif what == "width":
        msg.width += 1
    elif what == "row_step":
        msg.row_step = msg.point_step
        msg.data = bytes(msg.data)[: msg.row_step]
    elif what == "duplicate field":
        msg.fields = list(msg.fields) + [PointField(name="b1x", offset=8, datatype=FLOAT64, count=1)]
    return msg


@pytest.mark.parametrize("what", ["missing field", "int datatype", "count", "offset", "short data",
                                  "long data", "width", "row_step", "duplicate field"])
def test_malformed_cloud_raises(inst, what):
    with pytest.raises(ValueError):
        matches_from_cloud(_broken(inst, what))


def test_duplicate_field_names_are_refused_not_last_wins(inst):
    with pytest.raises(ValueError, match="duplicate field names \\['b1x'\\]"):
        matches_from_cloud(_broken(inst, "duplicate field"))


@pytest.mark.parametrize("datatype", [FLOAT64, FLOAT32])
@pytest.mark.parametrize("stated_big", [True, False])
def test_lying_is_bigendian_flag_is_named(inst, datatype, stated_big):
    """Data in one byte order, flag saying the other: the error names the flag, not 'zero vectors'."""
    msg = _custom_cloud(inst.f1[:30], inst.f2[:30], big_endian=not stated_big, dtype=datatype)
    msg.is_bigendian = stated_big
    with pytest.raises(ValueError, match="wrong is_bigendian flag"):
        matches_from_cloud(msg)


def test_huge_but_honest_bearings_are_not_mistaken_for_a_byte_order_lie(inst):
    p = pack_matches(inst.f1[:30] * 1e154, inst.f2[:30] * 1e200)
    f1, f2, _ = unpack_matches(p["fields"], p["point_step"], p["row_step"], p["width"], p["height"],
                               p["data"], False)
    np.testing.assert_allclose(f1, inst.f1[:30] * 1e154)


# ------------------------------------------------------------------------------------------ pose
def test_pose_from_result(inst, result):
    msg = pose_from_result(result, pose_covariance(result, inst.f1, inst.f2), stamp=Time(sec=7, nanosec=9),
                           frame_id="cam1")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 9, "cam1")
    p = msg.pose.pose
    np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], result.t)
    R = Rotation.from_quat([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w])
    np.testing.assert_allclose(R.as_matrix(), result.R, atol=1e-12)
    C = np.array(msg.pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0
    t = result.t
    assert t @ C[:3, :3] @ t == pytest.approx(UNOBSERVABLE_VARIANCE, rel=1e-3)  # scale unobservable
    assert 0 < np.diag(C[3:, 3:]).max() < 1e-4  # rotation: a real (small) estimate, rad²


def test_quaternion_matches_scipy_including_half_turns():
    """Same component picked first and the same sign as scipy, also at 180 degrees (ties of the diagonal)."""
    Rs = list(Rotation.random(500, random_state=3).as_matrix())
    for angle in (np.pi, np.pi - 1e-9, 1e-12, 0.0):
        for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1], [0, 1, -1]):
            Rs.append(Rotation.from_rotvec(angle * np.array(axis) / np.linalg.norm(axis)).as_matrix())
    for R in Rs:
        np.testing.assert_allclose(quaternion_xyzw(R), Rotation.from_matrix(R).as_quat(), atol=1e-15)


def test_pose_pure_rotation_marks_translation_unobservable(inst, result):
    res = dataclasses.replace(result, status="pure_rotation")
    C = np.array(pose_from_result(res, pose_covariance(res, inst.f1, inst.f2)).pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(C[:3, :3], UNOBSERVABLE_VARIANCE * np.eye(3))
    assert np.all(C[:3, 3:] == 0) and 0 < np.diag(C[3:, 3:]).max() < 1e-2


def test_pose_without_rotation_raises(result):
    with pytest.raises(ValueError):
        pose_from_result(dataclasses.replace(result, R=None, t=None, status="insufficient_data"),
                         np.eye(6))
    with pytest.raises(ValueError):
        pose_from_result(result, np.eye(3))


def _gauss_newton(f1, f2, R, t, iters=6):
    """Local minimum of the epipolar cost near (R, t) (independent of the solvers under test)."""
    for _ in range(iters):
        r, J = epipolar_jacobian(f1, f2, R, t)
        d = -np.linalg.lstsq(J, r, rcond=None)[0]
        R, t = exp_so3(d[:3]) @ R, t + tangent_basis(t) @ d[3:]
        t = t / np.linalg.norm(t)
    return R, t


def test_rotation_covariance_matches_monte_carlo():
    """GN covariance vs the empirical spread of the optimum (σ = 0.5 px, fixed geometry)."""
    base = make_instance(3, num_points=100, sigma_px=0.0)
    rng = np.random.default_rng(0)
    errs, covs = [], []
    for _ in range(100):
        g1, g2 = add_pixel_noise(base.f1, 0.5, rng), add_pixel_noise(base.f2, 0.5, rng)
        R, t = _gauss_newton(g1, g2, base.R, base.t)
        errs.append(log_so3(R @ base.R.T))
        covs.append(relative_pose_covariance(g1, g2, R, t)[3:, 3:])
    ratio = np.trace(np.cov(np.array(errs).T)) / np.trace(np.mean(covs, axis=0))
    assert 0.6 < ratio < 1.6


def test_rotation_only_covariance_is_finite():
    inst = make_instance(2, num_points=50, translation=0.0)
    C = rotation_only_covariance(inst.f1, inst.f2, inst.R)
    assert np.all(np.isfinite(C)) and np.linalg.eigvalsh(C[3:, 3:]).min() > 0


# ----------------------------------------------------------------------------------- diagnostics
def test_level_for_status():
    assert level_for_status("certified") == OK == b"\x00"
    for s in ("uncertified", "pure_rotation", "ambiguous"):
        assert level_for_status(s) == WARN == b"\x01"
    for s in ("insufficient_data", "invalid_input", "solver_failure", "no_consensus", "solver_timeout",
              "something_new"):
        assert level_for_status(s) == ERROR == b"\x02"
    assert {"no_consensus", "solver_timeout"} <= set(STATUSES)


def test_diagnostic_from_result(result):
    res = dataclasses.replace(result, status="certified", certified=True, lower_bound=result.cost - 1e-12,
                              gap=1e-12)
    st = diagnostic_from_result(res, "relpose", level_for_status(res.status), stamp=Time(sec=1, nanosec=5),
                                queue_dropped=3)
    assert st.name == "relpose: certificate" and st.level == OK
    assert [kv.key for kv in st.values] == list(DIAGNOSTIC_KEYS)
    v = diagnostic_values(st)
    assert v["certified"] == "true" and v["status"] == "certified" and v["method"] == "8pt+eig"
    assert float(v["gap"]) == 1e-12 and float(v["cost"]) == res.cost
    assert float(v["relative_gap"]) == pytest.approx(1e-12 / res.cost)
    assert v["num_pairs"] == "100" and v["queue_dropped"] == "3" and v["stamp"] == "1.000000005"
    assert v["num_inliers"] == "100"  # no robust mode: the certificate refers to every pair
    assert float(v["solve_time_ms"]) >= 0
    mask = np.zeros(100, bool)
    mask[:60] = True
    v = diagnostic_values(diagnostic_from_result(dataclasses.replace(res, inliers=mask), "relpose", OK))
    assert v["num_pairs"] == "100" and v["num_inliers"] == "60"


def test_diagnostic_reports_the_refinement(result):
    assert result.refined and result.refinement_angle_deg is not None and result.direction_sigma_deg is not None
    v = diagnostic_values(diagnostic_from_result(result, "relpose", WARN))
    assert v["refined"] == "true"
    assert float(v["refinement_angle_deg"]) == result.refinement_angle_deg
    assert float(v["direction_sigma_deg"]) == result.direction_sigma_deg
    plain = dataclasses.replace(result, refined=False, refinement_angle_deg=None, direction_sigma_deg=None)
    v = diagnostic_values(diagnostic_from_result(plain, "relpose", WARN))
    assert (v["refined"], v["refinement_angle_deg"], v["direction_sigma_deg"]) == ("false", "nan", "nan")


def test_diagnostic_message_names_the_degeneracy(result):
    why = "a second minimum of the geometric cost within noise, outside the local covariance"
    amb = dataclasses.replace(result, status="ambiguous", info=dict(result.info, degeneracy=why))
    assert why in diagnostic_from_result(amb, "relpose", WARN).message
    ok = dataclasses.replace(result, status="certified", info=dict(result.info, degeneracy=why))
    assert why not in diagnostic_from_result(ok, "relpose", OK).message  # only a degenerate status says why


def test_diagnostic_uncertified_has_nan_bounds(result):
    v = diagnostic_values(diagnostic_from_result(result, "relpose", WARN))
    assert v["certified"] == "false" and v["lower_bound"] == "nan" and v["gap"] == "nan"


def test_diagnostic_error():
    st = diagnostic_error("relpose", "missing fields ['b2y']", stamp=Time(sec=2), queue_dropped=1,
                          num_pairs=20, method="auto")
    assert st.level == ERROR and "missing fields" in st.message
    assert [kv.key for kv in st.values] == list(DIAGNOSTIC_KEYS)
    v = diagnostic_values(st)
    assert v["status"] == "invalid_input" and v["certified"] == "false" and v["num_pairs"] == "20"
    assert v["num_inliers"] == "0"


def test_msg_adapters_import_no_solver_code():
    import subprocess
    import sys

    code = ("import sys, msg_adapters.pointcloud, msg_adapters.ros_messages; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'relpose_ros'); "
            "sys.exit(', '.join(bad) or None)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
