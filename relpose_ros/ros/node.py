"""ROS 2 node `relpose` (console script relpose_node): matched bearings in, certified pose out.

sub  matches          sensor_msgs/PointCloud2 (fields b1x b1y b1z b2x b2y b2z [weight])
pub  relative_pose    geometry_msgs/PoseWithCovarianceStamped (camera 2 in camera 1, |t| = 1)
pub  /diagnostics     diagnostic_msgs/DiagnosticArray, status "<node name>: certificate"

The subscription callback only validates, converts and submits to a BoundedWorker (keep newest,
drops counted); the worker thread solves (by default in a child process, see solver_process) and
publishes. stats() / wait_idle() let in-process tools account for every input.
"""
from __future__ import annotations

import signal
import sys
import threading
from dataclasses import dataclass

import numpy as np
import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped

from msg_adapters.ros_messages import (ERROR, OK, WARN, diagnostic_array, diagnostic_error,
                                       diagnostic_from_result, level_for_status, matches_from_cloud,
                                       pose_from_result)

from relpose_ros import single_threaded_blas
from relpose_ros.core import METHODS, solve_relative_pose
from relpose_ros.problem import validate_bearings
from relpose_ros.ros.worker import BoundedWorker

ROBUST_MODES = ("none", "ransac", "gnc")
OUTPUT_DEPTH = 100  # keep-last depth of relative_pose and /diagnostics (at least qos_depth)


def _int_range(lo, hi):
    return {"integer_range": [IntegerRange(from_value=lo, to_value=hi, step=1)]}


def _float_range(lo, hi):
    return {"floating_point_range": [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]}


# name: (default, description, extra descriptor fields). Mirrored in config/relpose.yaml.
PARAMETERS = {
    "method": ("auto", "solver: " + " | ".join(METHODS), {}),
    "robust": ("ransac", "outlier handling: none | ransac | gnc", {}),
    "min_pairs": (8, "inputs with fewer pairs are rejected (ERROR)", _int_range(5, 1_000_000)),
    "abs_tol": (1e-9, "certificate: certified iff gap <= max(abs_tol x smallest weight, rel_tol * cost)",
                _float_range(0.0, 1e-6)),
    "rel_tol": (1e-6, "certificate relative tolerance", _float_range(1e-15, 1e-3)),
    "queue_size": (1, "inputs waiting for the worker; the oldest is dropped when full",
                   {**_int_range(1, 1000), "read_only": True}),
    "qos_depth": (10, "keep-last depth of the reliable matches subscription (outputs: >= 100)",
                  {**_int_range(1, 1000), "read_only": True}),
    "reference_frame": ("", "frame_id of relative_pose; empty = the input's frame_id", {}),
    "max_pairs": (2000, "above it, evenly spaced pairs are kept (0 = no limit)", _int_range(0, 10_000_000)),
    "publish_uncertified": (True, "publish a pose for WARN results (uncertified, degenerate)", {}),
    "solver_process": (True, "solve in a child process so the executor stays responsive",
                       {"read_only": True}),
    "refine": ("sampson", "published pose: sampson (refined certified optimum) | none (certified optimum)", {}),
    "focal_px": (0.0, "camera focal length in pixels (0 = unknown: angular default threshold)",
                 _float_range(0.0, 1e7)),
    "threshold_px": (1.0, "inlier threshold and refinement loss scale in pixels (with focal_px)",
                     _float_range(1e-3, 1e3)),
}
_CHOICES = {"method": METHODS, "robust": ROBUST_MODES, "refine": ("sampson", "none")}
_CONFIG_KEYS = ("method", "robust", "min_pairs", "abs_tol", "rel_tol", "max_pairs",
                "reference_frame", "publish_uncertified", "refine", "focal_px", "threshold_px")


@dataclass(frozen=True)
class SolveConfig:
    method: str
    robust: str
    min_pairs: int
    abs_tol: float
    rel_tol: float
    max_pairs: int
    reference_frame: str
    publish_uncertified: bool
    refine: str
    focal_px: float
    threshold_px: float


@dataclass(frozen=True)
class Job:
    f1: np.ndarray
    f2: np.ndarray
    weights: np.ndarray | None
    stamp: object  # builtin_interfaces/Time of the input
    frame_id: str  # output frame
    config: SolveConfig


@dataclass(frozen=True)
class NodeStats:
    """Input accounting. When idle (pending == 0): received == accounted."""

    received: int  # matches messages taken by the callback
    rejected: int  # invalid input: ERROR diagnostic, no pose
    dropped: int  # replaced in the queue by a newer input (or discarded at shutdown)
    published: int  # a pose was published
    unpublished: int  # solved with a WARN result, publish_uncertified false: WARN diagnostic only
    failed: int  # solver exception or ERROR result: ERROR diagnostic, no pose
    pending: int  # queued or being solved

    @property
    def accounted(self) -> int:
        return self.rejected + self.dropped + self.published + self.unpublished + self.failed


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=depth)


def subsample_indices(n: int, max_pairs: int) -> np.ndarray | None:
    """Deterministic subsampling: max_pairs evenly spaced indices (first and last kept), None if n fits."""
    if max_pairs <= 0 or n <= max_pairs:
        return None
    return np.unique(np.round(np.linspace(0, n - 1, max_pairs)).astype(int))


class RelPoseNode(Node):
    """The relpose node. solve_fn (tests, tools) replaces the solver and the child process."""

    def __init__(self, node_name: str = "relpose", *, solve_fn=None, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(("received", "rejected", "published", "unpublished", "failed"), 0)
        self._closed = False
        self.add_on_set_parameters_callback(self._check_parameters)
        for name, (default, text, extra) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text, **extra))
        self._solver_proc = None
        if solve_fn is None and self._param("solver_process"):
            from relpose_ros.ros.solver_process import ProcessSolver

            solve_fn = self._solver_proc = ProcessSolver()
        self._solve_fn = solve_fn or solve_relative_pose
        self._worker = BoundedWorker(self._process, self._param("queue_size"),
                                     on_error=self._on_worker_error, name=f"{node_name}-worker")
        depth = self._param("qos_depth")
        out_qos = _reliable(max(depth, OUTPUT_DEPTH))
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, "relative_pose", out_qos)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", out_qos)
        self._worker.start()
        self._sub = self.create_subscription(PointCloud2, "matches", self._on_matches, _reliable(depth))
        self.get_logger().info(f"ready: method={self._param('method')} robust={self._param('robust')} "
                               f"input={self._sub.topic_name} output={self._pose_pub.topic_name}")

    # ----------------------------------------------------------------------------- public helpers
    def stats(self) -> NodeStats:
        """Counters for tools that account for every input (see NodeStats)."""
        w = self._worker.stats()
        with self._lock:
            return NodeStats(dropped=w.dropped, pending=w.pending, **self._counts)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no input is queued or being solved (does not spin the executor)."""
        return self._worker.wait_idle(timeout)

    def destroy_node(self):
        """Stop and join the worker (queued inputs count as dropped), then destroy the node."""
        if not self._closed:
            self._closed = True
            self._worker.stop()
            if self._solver_proc is not None:
                self._solver_proc.close()
        return super().destroy_node()

    # ------------------------------------------------------------------------------- parameters
    def _param(self, name):
        return self.get_parameter(name).value

    def _check_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name in _CHOICES and p.value not in _CHOICES[p.name]:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} must be one of {_CHOICES[p.name]}")
        return SetParametersResult(successful=True)

    def _config(self) -> SolveConfig:
        return SolveConfig(*(p.value for p in self.get_parameters(_CONFIG_KEYS)))

    # ------------------------------------------------------------------------- executor thread
    def _count(self, key: str) -> None:
        with self._lock:
            self._counts[key] += 1

    def _on_matches(self, msg: PointCloud2) -> None:
        """Validate and convert, then hand over to the worker. Never solves."""
        self._count("received")
        cfg = self._config()
        try:
            job = self._make_job(msg, cfg)
        except Exception as exc:  # noqa: BLE001 - any malformed message is rejected, never raised
            self._count("rejected")
            self._publish_error(str(exc), msg.header.stamp, "invalid_input", msg.width * msg.height,
                                cfg.method)
            return
        self._worker.submit(job)

    def _make_job(self, msg: PointCloud2, cfg: SolveConfig) -> Job:
        f1, f2, w = matches_from_cloud(msg)
        validate_bearings(f1, f2, w)
        if len(f1) < cfg.min_pairs:
            raise ValueError(f"{len(f1)} pairs < min_pairs {cfg.min_pairs}")
        idx = subsample_indices(len(f1), max(cfg.max_pairs, cfg.min_pairs) if cfg.max_pairs else 0)
        if idx is not None:
            f1, f2, w = f1[idx], f2[idx], None if w is None else w[idx]
        return Job(f1, f2, w, msg.header.stamp, cfg.reference_frame or msg.header.frame_id, cfg)

    # --------------------------------------------------------------------------- worker thread
    def _process(self, job: Job) -> None:
        c = job.config
        try:
            res = self._solve_fn(job.f1, job.f2, method=c.method, weights=job.weights,
                                 robust=None if c.robust == "none" else c.robust, abs_tol=c.abs_tol,
                                 rel_tol=c.rel_tol, min_pairs=c.min_pairs,
                                 refine=None if c.refine == "none" else c.refine,
                                 focal_px=c.focal_px or None, threshold_px=c.threshold_px)
        except ValueError as exc:
            return self._fail(job, f"solver rejected the input: {exc}", "invalid_input")
        except Exception as exc:  # noqa: BLE001 - any solver exception is reported, node keeps serving
            return self._fail(job, f"solver raised {exc!r}", "solver_failure")
        self._publish_result(job, res)

    def _publish_result(self, job: Job, res) -> None:
        level = level_for_status(res.status)
        publish = res.R is not None and (level == OK or (level == WARN and job.config.publish_uncertified))
        if publish:
            self._pose_pub.publish(pose_from_result(res, job.f1, job.f2, job.weights, stamp=job.stamp,
                                                    frame_id=job.frame_id))
        dropped = self._worker.stats().dropped
        self._publish_diag(diagnostic_from_result(res, self.get_name(), stamp=job.stamp,
                                                  queue_dropped=dropped))
        self._count("published" if publish else "failed" if level == ERROR else "unpublished")

    def _fail(self, job: Job, reason: str, status: str) -> None:
        self._count("failed")
        self._publish_error(reason, job.stamp, status, len(job.f1), job.config.method)

    def _on_worker_error(self, job: Job, exc: BaseException) -> None:
        """_process raised (e.g. while building the pose message): report, keep serving."""
        self._fail(job, f"processing raised {exc!r}", "solver_failure")

    def _publish_error(self, reason: str, stamp, status: str, num_pairs: int, method: str) -> None:
        self.get_logger().warning(f"{status}: {reason}", throttle_duration_sec=5.0)
        self._publish_diag(diagnostic_error(self.get_name(), reason, status=status, stamp=stamp,
                                            queue_dropped=self._worker.stats().dropped,
                                            num_pairs=num_pairs, method=method))

    def _publish_diag(self, status) -> None:
        self._diag_pub.publish(diagnostic_array(status, self.get_clock().now().to_msg()))


# ------------------------------------------------------------------------------------------- main
def _spin_until_stopped(node: Node, stop: threading.Event) -> None:
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)


def main(args=None) -> int:
    """rclpy init, spin until SIGINT/SIGTERM, stop and join the worker, shut down; exit code 0."""
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    node, code = None, 0
    try:
        single_threaded_blas()  # in-process solves (solver_process false)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = RelPoseNode()
        _spin_until_stopped(node, stop)
    except Exception as exc:  # noqa: BLE001 - bad arguments or parameter overrides: one line, exit 1
        print(f"relpose_node: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


if __name__ == "__main__":
    sys.exit(main())
