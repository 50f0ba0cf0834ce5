"""rclpy message <-> numpy / RelPoseResult conversions (pure functions, no node).

- cloud_from_matches / matches_from_cloud / focal_px_from_cloud: the `matches` PointCloud2, built on
  msg_adapters.pointcloud (point_step, offsets, datatypes, endianness and row_step honoured).
- pose_from_result: RelPoseResult + a 6x6 covariance (computed by the caller) -> PoseWithCovarianceStamped.
- diagnostic_from_result / diagnostic_error: the "<node name>: certificate" DiagnosticStatus;
  state_diagnostic: any other named status (the node's periodic "<node name>: state").
Knows message layouts only: no solver code is imported here; levels and covariances come from the caller.
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from .pointcloud import (BEARING_FIELDS, FLOAT32, FLOAT64, WEIGHT_FIELD, pack_matches, unpack_focal_px,
                         unpack_matches)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR  # bytes in rclpy
DIAGNOSTIC_KEYS = ("certified", "cost", "lower_bound", "gap", "relative_gap", "status", "method",
                   "num_pairs", "num_inliers", "solve_time_ms", "queue_dropped", "stamp", "refined",
                   "refinement_angle_deg", "direction_sigma_deg", "focal_px")


# ------------------------------------------------------------------------------------ PointCloud2
def cloud_from_matches(f1, f2, weights=None, *, stamp: Time | None = None, frame_id: str = "",
                       datatype: int = FLOAT64, focal_px: float | None = None) -> PointCloud2:
    """Bearing pairs (N, 3) x 2 (+ optional weights, focal_px field) -> `matches` PointCloud2
    (height 1, width N)."""
    p = pack_matches(f1, f2, weights, datatype, focal_px)
    msg = PointCloud2()
    msg.header = Header(stamp=stamp or Time(), frame_id=frame_id)
    msg.height, msg.width = p["height"], p["width"]
    msg.fields = [PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in p["fields"]]
    msg.is_bigendian, msg.point_step, msg.row_step = p["is_bigendian"], p["point_step"], p["row_step"]
    msg.data = p["data"]
    msg.is_dense = True
    return msg


def matches_from_cloud(msg: PointCloud2):
    """`matches` PointCloud2 -> (f1, f2, weights or None), float64 arrays; ValueError with the reason.

    Stricter than unpack_matches: bearing/weight fields must be FLOAT32 or FLOAT64 and the data must
    be exactly row_step * height bytes.
    """
    fields = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    for name, _, dtype, _ in fields:
        if name in BEARING_FIELDS + (WEIGHT_FIELD,) and dtype not in (FLOAT32, FLOAT64):
            raise ValueError(f"field {name} has datatype {dtype}, expected FLOAT32 (7) or FLOAT64 (8)")
    if len(msg.data) != msg.row_step * msg.height:
        raise ValueError(f"data has {len(msg.data)} bytes, expected row_step*height = "
                         f"{msg.row_step * msg.height}")
    return unpack_matches(fields, msg.point_step, msg.row_step, msg.width, msg.height, msg.data,
                          msg.is_bigendian)


def focal_px_from_cloud(msg: PointCloud2) -> float | None:
    """The optional `focal_px` field of a `matches` cloud (None when absent)."""
    return unpack_focal_px([(f.name, f.offset, f.datatype, f.count) for f in msg.fields], msg.point_step,
                           msg.width, msg.data, msg.is_bigendian)


# ------------------------------------------------------------------------------------------ pose
def pose_from_result(res, covariance, *, stamp: Time | None = None,
                     frame_id: str = "") -> PoseWithCovarianceStamped:
    """RelPoseResult -> PoseWithCovarianceStamped: camera 2 in camera 1 (X1 = R X2 + s t), |t| = 1.

    position = t (unit; zero for a pure rotation without t), orientation = R as a quaternion.
    covariance: 6x6 over (x, y, z, rot X, rot Y, rot Z), stored row-major.
    Raises ValueError when res has no rotation or the covariance is not 6x6.
    """
    if res.R is None:
        raise ValueError(f"result with status {res.status!r} has no pose")
    covariance = np.asarray(covariance, dtype=float)
    if covariance.shape != (6, 6):
        raise ValueError(f"covariance must be 6x6, got {covariance.shape}")
    msg = PoseWithCovarianceStamped()
    msg.header = Header(stamp=stamp or Time(), frame_id=frame_id)
    t = np.zeros(3) if res.t is None else np.asarray(res.t, float)
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in t)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quaternion_xyzw(res.R)
    msg.pose.covariance = covariance.ravel().tolist()
    return msg


def quaternion_xyzw(R) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix, as scipy's Rotation.from_matrix(R).as_quat():
    the largest of trace, R00, R11, R22 picks the component computed first (Shepperd's method), that
    component is positive. Plain Python floats: scipy's per-call overhead dominates at one matrix."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(R, float).tolist()
    tr = a + e + i
    k = max(range(4), key=(a, e, i, tr).__getitem__)
    if k == 3:
        q = (h - f, c - g, d - b, 1.0 + tr)
    elif k == 0:
        q = (1.0 + a - e - i, b + d, g + c, h - f)
    elif k == 1:
        q = (b + d, 1.0 + e - a - i, h + f, c - g)
    else:
        q = (g + c, h + f, 1.0 + i - a - e, d - b)
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


# ----------------------------------------------------------------------------------- diagnostics
def stamp_str(stamp: Time | None) -> str:
    return "" if stamp is None else f"{stamp.sec}.{stamp.nanosec:09d}"


def _num(x) -> str:
    """Full-precision float text; 'nan' when not available (float() parses both)."""
    return "nan" if x is None or not math.isfinite(float(x)) else repr(float(x))


def _status(node_name, level, message, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=f"{node_name}: certificate", message=message,
                            hardware_id=node_name,
                            values=[KeyValue(key=k, value=values[k]) for k in DIAGNOSTIC_KEYS])


def _message(res) -> str:
    if "reason" in res.info:
        return f"{res.status}: {res.info['reason']}"
    if "error" in res.info:
        return f"{res.status}: {res.info['error']}"
    degenerate = res.status in ("ambiguous", "pure_rotation") and "degeneracy" in res.info
    why = f" ({res.info['degeneracy']})" if degenerate else ""
    if res.gap is None:
        return f"{res.status}{why}: method {res.method} gives no certificate"
    return f"{res.status}{why}: gap {res.gap:.3g} (cost {res.cost:.3g})"


def diagnostic_from_result(res, node_name: str, level: bytes, *, stamp: Time | None = None,
                           queue_dropped: int = 0, focal_px: float | None = None) -> DiagnosticStatus:
    """RelPoseResult -> DiagnosticStatus with the KeyValues DIAGNOSTIC_KEYS (values are strings);
    focal_px: the focal length the pixel thresholds used (nan: unknown, angular default)."""
    values = {"certified": "true" if res.certified else "false", "cost": _num(res.cost),
              "lower_bound": _num(res.lower_bound), "gap": _num(res.gap),
              "relative_gap": _num(res.relative_gap), "status": res.status, "method": res.method,
              "num_pairs": str(res.num_pairs), "num_inliers": str(_num_inliers(res)),
              "solve_time_ms": _num(res.solve_time_s * 1e3),
              "queue_dropped": str(queue_dropped), "stamp": stamp_str(stamp),
              "refined": "true" if res.refined else "false",
              "refinement_angle_deg": _num(res.refinement_angle_deg),
              "direction_sigma_deg": _num(res.direction_sigma_deg),
              "focal_px": _num(focal_px)}
    return _status(node_name, level, _message(res), values)


def _num_inliers(res) -> int:
    """Pairs the pose and its certificate refer to: the robust consensus set, else all pairs."""
    return res.num_pairs if res.inliers is None else int(np.count_nonzero(res.inliers))


def diagnostic_error(node_name: str, reason: str, *, status: str = "invalid_input",
                     stamp: Time | None = None, queue_dropped: int = 0, num_pairs: int = 0,
                     method: str = "") -> DiagnosticStatus:
    """ERROR DiagnosticStatus for input that was rejected or a solve that raised; message = reason."""
    values = {k: "nan" for k in DIAGNOSTIC_KEYS}
    values.update(certified="false", status=status, method=method, num_pairs=str(num_pairs),
                  num_inliers="0", queue_dropped=str(queue_dropped), stamp=stamp_str(stamp))
    return _status(node_name, ERROR, f"{status}: {reason}", values)


def state_diagnostic(name: str, hardware_id: str, level: bytes, message: str,
                     values: dict) -> DiagnosticStatus:
    """DiagnosticStatus `name` with values {key: str} in their order (diagnostic_updater style)."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def diagnostic_array(status: DiagnosticStatus, stamp: Time | None = None) -> DiagnosticArray:
    return DiagnosticArray(header=Header(stamp=stamp or Time()), status=[status])


def diagnostic_values(status: DiagnosticStatus) -> dict:
    """KeyValues of a DiagnosticStatus as a dict (for consumers and tests)."""
    return {kv.key: kv.value for kv in status.values}
