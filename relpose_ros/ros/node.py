"""ROS 2 node `relpose` (console script relpose_node): matched bearings in, certified pose out.

sub  matches          sensor_msgs/PointCloud2 (fields b1x b1y b1z b2x b2y b2z [weight] [focal_px])
sub  <camera_info_topic>  sensor_msgs/CameraInfo (optional: the focal length of pixel thresholds)
pub  relative_pose    geometry_msgs/PoseWithCovarianceStamped (camera 2 in camera 1, |t| = 1)
pub  /diagnostics     "<node name>: certificate" per input, "<node name>: state" every state_period

The subscription callback only counts the input and queues its serialized bytes (O(1): the executor
takes every message as it arrives, so the DDS history does not overflow behind a slow decode). A
BoundedWorker (keep newest, drops counted) thread drops inputs older than max_input_age, decodes,
validates, solves (by default in a child process with a deadline, see solver_process) and
publishes; with solver_workers > 1, that many threads do so concurrently, each with its own
child. Every input ends as exactly one of: answered (a certificate diagnostic, with or without
a pose), dropped and counted (queue_dropped), see NodeStats.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
import time
from dataclasses import dataclass
from functools import partial

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, PointCloud2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped

from msg_adapters.camera_info import intrinsics_from_msg
from msg_adapters.ros_messages import (ERROR, OK, WARN, diagnostic_array, diagnostic_error,
                                       diagnostic_from_result, focal_px_from_cloud, matches_from_cloud,
                                       pose_from_result)

from relpose_ros import single_threaded_blas
from relpose_ros.core import solve_relative_pose
from relpose_ros.problem import subsample_indices, validate_bearings
from relpose_ros.ros.lifecycle import run_node
from relpose_ros.ros.node_state import FAILED_PROC_STATES, state_status
from relpose_ros.ros.params import CONFIG_KEYS, PARAMETERS, SolveConfig, choice_error, solve_config
from relpose_ros.ros.pose_covariance import pose_covariance
from relpose_ros.ros.solver_process import InputStale, SolverClosed, SolverTimeout
from relpose_ros.ros.status_levels import level_for_status
from relpose_ros.ros.worker import BoundedWorker

OUTPUT_DEPTH = 100  # keep-last depth of relative_pose and /diagnostics (at least qos_depth)
SHUTDOWN_GRACE_S = 0.5  # a solve in progress at shutdown gets this long before its child is killed


@dataclass(frozen=True)
class Job:
    raw: bytes  # the serialized PointCloud2
    received: float  # time.monotonic() when the publisher wrote it (see _on_matches)
    config: SolveConfig


@dataclass(frozen=True)
class Input:
    f1: np.ndarray
    f2: np.ndarray
    weights: np.ndarray | None
    stamp: object  # builtin_interfaces/Time of the input
    frame_id: str  # output frame
    focal_px: float | None = None  # the input's focal_px field


@dataclass(frozen=True)
class NodeStats:
    """Input accounting. When idle (pending == 0): received == accounted."""

    received: int  # matches messages taken by the callback
    rejected: int  # invalid input: ERROR diagnostic, no pose
    dropped: int  # replaced in the queue by a newer input, or discarded at shutdown: no answer
    stale: int  # older than max_input_age when the worker took it or the solver child reached it: no answer
    published: int  # a pose was published
    unpublished: int  # solved with a WARN result, publish_uncertified false: WARN diagnostic only
    failed: int  # solver exception, timeout or ERROR result: ERROR diagnostic, no pose
    pending: int  # queued or being solved
    timeouts: int = 0  # of failed: solver_timeout (the solver child's count, ProcessSolver.timeouts)
    dds_lost: int = 0  # lost by the middleware before the callback: sequence gaps (not in received)

    @property
    def answered(self) -> int:
        return self.rejected + self.published + self.unpublished + self.failed

    @property
    def queue_dropped(self) -> int:
        """Every input without an answer: published inputs == answered + queue_dropped."""
        return self.dropped + self.stale + self.dds_lost

    @property
    def accounted(self) -> int:
        """Received inputs answered or dropped (dds_lost were never received)."""
        return self.answered + self.dropped + self.stale


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=depth)


class RelPoseNode(Node):
    """The relpose node. solve_fn (tests, tools) replaces the solver and the child process."""

    def __init__(self, node_name: str = "relpose", *, solve_fn=None, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(("received", "rejected", "stale", "published", "unpublished",
                                      "failed", "dds_lost", "discarded"), 0)
        self._closed = False
        self._started = time.monotonic()
        self._last_answer: float | None = None
        self._busy_since: dict = {}  # in-thread solves only: one key per solve running -> its monotonic start
        self._local = threading.local()  # each worker thread's solver child
        self._config_version = 0  # bumped after every parameter change
        self._config_cache: tuple = (-1, None)  # (version, SolveConfig)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._parameters_changed)
        for name, (default, text, extra) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text, **extra))
        workers = self._param("solver_workers")
        self._solver_procs = []
        if solve_fn is None and self._param("solver_process"):
            from relpose_ros.ros.solver_process import ProcessSolver

            self._solver_procs = [ProcessSolver() for _ in range(workers)]
            if not all([p.wait_ready() for p in self._solver_procs]):
                self.get_logger().error("a solver process did not start; its inputs will fail")
        self._free_procs = list(self._solver_procs)
        self._solve_fn = solve_fn or solve_relative_pose
        self._worker = BoundedWorker(self._process, self._param("queue_size"), on_error=self._on_worker_error,
                                     name=f"{node_name}-worker", threads=workers)
        depth = self._param("qos_depth")
        out_qos = _reliable(max(depth, OUTPUT_DEPTH))
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, "relative_pose", out_qos)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", out_qos)
        self._worker.start()
        self._last_seq: int | None = None
        self._sub = self.create_subscription(PointCloud2, "matches", self._on_matches, _reliable(depth),
                                             raw=True)
        self._camera_focal: float | None = None
        if self._param("camera_info_topic"):
            self._info_sub = self.create_subscription(CameraInfo, self._param("camera_info_topic"),
                                                      self._on_camera_info, _reliable(1))
        self._state_prev: NodeStats | None = None
        self._state_timer = self.create_timer(self._param("state_period"), self._publish_state)
        self.get_logger().info(f"ready: method={self._param('method')} robust={self._param('robust')} "
                               f"input={self._sub.topic_name} output={self._pose_pub.topic_name}")

    # ----------------------------------------------------------------------------- public helpers
    def stats(self) -> NodeStats:
        """Counters for tools that account for every input (see NodeStats)."""
        w = self._worker.stats()
        with self._lock:
            c = dict(self._counts)
        timeouts = sum(p.timeouts for p in self._solver_procs)
        return NodeStats(dropped=w.dropped + c.pop("discarded"), pending=w.pending, timeouts=timeouts, **c)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no input is queued or being solved (does not spin the executor)."""
        return self._worker.wait_idle(timeout)

    def solver_state(self):
        """SolverState of the solver children (None when solving in-thread): the one to report (a
        stopped or dead child first, else the one whose call has waited longest), with the
        replacement counts summed over all of them."""
        states = [p.state() for p in self._solver_procs]
        if not states:
            return None
        failed = [st for st in states if st.proc_state in FAILED_PROC_STATES]
        pick = failed[0] if failed else max(states, key=lambda st: -1.0 if st.busy_s is None else st.busy_s)
        return dataclasses.replace(pick, **{k: sum(getattr(st, k) for st in states)
                                            for k in ("respawns", "timeouts", "crashes")})

    def destroy_node(self):
        """Bounded shutdown: queued inputs are dropped, a solve in progress gets SHUTDOWN_GRACE_S,
        then the solver child is killed and the worker joined (never waits on a hung child)."""
        if not self._closed:
            self._closed = True
            self._worker.stop(timeout=SHUTDOWN_GRACE_S)
            for p in self._solver_procs:
                p.close()
            self._worker.stop(timeout=1.0)
        return super().destroy_node()

    # ------------------------------------------------------------------------------- parameters
    def _param(self, name):
        return self.get_parameter(name).value

    def _check_parameters(self, params) -> SetParametersResult:
        for p in params:
            reason = choice_error(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _config(self) -> SolveConfig:
        """The current parameters as one immutable snapshot, rebuilt only after a parameter changed
        (a change racing with the rebuild leaves the cache one version behind, so it is rebuilt again)."""
        version, cached = self._config_cache
        if version == self._config_version:
            return cached
        version = self._config_version
        cfg = solve_config({p.name: p.value for p in self.get_parameters(CONFIG_KEYS)})
        self._config_cache = (version, cfg)
        return cfg

    def _parameters_changed(self, params) -> None:
        self._config_version += 1

    # ------------------------------------------------------------------------- executor thread
    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counts[key] += n

    def _on_matches(self, raw: bytes, info: dict) -> None:
        """Count and queue the serialized message. Never decodes or solves.

        Its age starts when the publisher wrote it (DDS source timestamp, else reception time), so
        time spent in transport and in the DDS history counts; a clock ahead of ours counts as age 0.
        Gaps in the publication sequence numbers are inputs the middleware lost (dds_lost)."""
        now = time.monotonic()
        self._count("received")
        self._count_sequence_gap(info.get("publication_sequence_number"))
        written = info.get("source_timestamp") or info.get("received_timestamp")
        age = max(0.0, (time.time_ns() - written) * 1e-9) if written else 0.0
        self._worker.submit(Job(raw, now - age, self._config()))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        """Keep sqrt(fx fy) of the latest valid CameraInfo; an invalid one is logged and ignored."""
        try:
            K = intrinsics_from_msg(msg).K
        except ValueError as exc:
            self.get_logger().warning(f"ignoring camera_info: {exc}", throttle_duration_sec=5.0)
            return
        self._camera_focal = float(np.sqrt(K[0, 0] * K[1, 1]))

    def _focal_px(self, inp: Input, cfg: SolveConfig) -> float | None:
        """Focal length of the pixel thresholds: the parameter, else the input's field, else camera_info."""
        return cfg.focal_px or inp.focal_px or self._camera_focal

    def _count_sequence_gap(self, seq) -> None:
        """Sequence numbers are per publisher and the rmw gives no publisher id, so gaps are counted
        only while exactly one publisher is matched; a lower number (new publisher) resets."""
        last, self._last_seq = self._last_seq, seq
        if seq is None or last is None or seq <= last + 1 or self._sub.get_publisher_count() != 1:
            return
        self._count("dds_lost", seq - last - 1)

    def _publish_state(self) -> None:
        """The periodic '<node>: state' diagnostic (counters, solver child, last answer age)."""
        if self._closed:
            return
        stats, cfg = self.stats(), self._config()
        with self._lock:
            busy, last = min(self._busy_since.values(), default=None), self._last_answer
        now = time.monotonic()
        solver = self.solver_state()
        if solver is not None:  # from when the child started on the call (not while it was queued behind another)
            busy_s = solver.busy_s
        else:
            busy_s = None if busy is None else now - busy
        status = state_status(self.get_name(), stats, self._state_prev, solver, busy_s=busy_s,
                              last_answer_age_s=None if last is None else now - last,
                              uptime_s=now - self._started, solve_timeout=cfg.solve_timeout)
        self._state_prev = stats
        self._publish_diag(status)

    # --------------------------------------------------------------------------- worker thread
    def _process(self, job: Job):
        """Decode and start the solve. With solver children the result is taken and published by the
        returned completion, which the worker calls after starting the next input (so the child
        solves it while this thread publishes); in-thread, solved and published here."""
        if self._too_old(job):
            return self._count("stale")
        msg = None
        try:
            msg = deserialize_message(job.raw, PointCloud2)
            inp = self._decode(msg, job.config)
        except Exception as exc:  # noqa: BLE001 - any malformed message is rejected, never raised
            self._count("rejected")
            stamp, n = (None, 0) if msg is None else (msg.header.stamp, msg.width * msg.height)
            return self._publish_error(str(exc), stamp, "invalid_input", n, job.config.method)
        key = None if self._solver_procs else object()  # the child reports its own busy time
        if key is not None:
            with self._lock:
                self._busy_since[key] = time.monotonic()
        try:
            result = self._start_solve(inp, job.config, job.received)
        except Exception as exc:  # noqa: BLE001 - reported by _complete like a solver exception
            result = partial(_reraise, exc)
        done = partial(self._complete, inp, job.config, result, key)
        if self._solver_procs:
            return done
        done()

    def _start_solve(self, inp: Input, c: SolveConfig, job_received: float):
        """A zero-argument callable giving the result: the solver child's call (already queued to it;
        the child skips it if it gets there after the input's max_input_age) or, in-thread, the solve."""
        kwargs = c.solve_kwargs(inp.weights, self._focal_px(inp, c))
        if self._solver_procs:
            stale_at = job_received + c.max_input_age if c.max_input_age > 0 else None
            return self._worker_solver().submit(inp.f1, inp.f2, timeout=c.solve_timeout, stale_at=stale_at,
                                                **kwargs).result
        return partial(self._solve_fn, inp.f1, inp.f2, **kwargs)

    def _complete(self, inp: Input, cfg: SolveConfig, result, key) -> None:
        """Take the solve's result (result()) and publish it, or the failure's ERROR diagnostic."""
        try:
            res = result()
        except SolverClosed:
            return self._count("discarded")
        except InputStale:  # queued behind a solve that outlasted its max_input_age: as at dequeue
            return self._count("stale")
        except SolverTimeout as exc:
            return self._fail(inp, cfg, str(exc), "solver_timeout")
        except ValueError as exc:
            return self._fail(inp, cfg, f"solver rejected the input: {exc}", "invalid_input")
        except Exception as exc:  # noqa: BLE001 - any solver exception is reported, node keeps serving
            return self._fail(inp, cfg, f"solver raised {exc!r}", "solver_failure")
        finally:
            if key is not None:
                with self._lock:
                    self._busy_since.pop(key, None)
        self._publish_result(inp, cfg, res)

    @staticmethod
    def _too_old(job: Job) -> bool:
        limit = job.config.max_input_age
        return limit > 0 and time.monotonic() - job.received > limit

    @staticmethod
    def _decode(msg: PointCloud2, cfg: SolveConfig) -> Input:
        f1, f2, w = matches_from_cloud(msg)
        focal = focal_px_from_cloud(msg)
        if focal is not None and not (np.isfinite(focal) and focal > 0):
            raise ValueError(f"focal_px field {focal} must be finite and positive")
        validate_bearings(f1, f2, w)
        if len(f1) < cfg.min_pairs:
            raise ValueError(f"{len(f1)} pairs < min_pairs {cfg.min_pairs}")
        idx = subsample_indices(len(f1), max(cfg.max_pairs, cfg.min_pairs) if cfg.max_pairs else 0)
        if idx is not None:
            f1, f2, w = f1[idx], f2[idx], None if w is None else w[idx]
        return Input(f1, f2, w, msg.header.stamp, cfg.reference_frame or msg.header.frame_id, focal)

    def _worker_solver(self):
        """The solver child of the calling worker thread (one per thread, bound at its first solve)."""
        proc = getattr(self._local, "proc", None)
        if proc is None:
            with self._lock:
                proc = self._local.proc = self._free_procs.pop()
        return proc

    def _publish_result(self, inp: Input, cfg: SolveConfig, res) -> None:
        level = level_for_status(res.status)
        publish = res.R is not None and (level == OK or (level == WARN and cfg.publish_uncertified))
        if publish:
            cov = pose_covariance(res, inp.f1, inp.f2, inp.weights)
            self._pose_pub.publish(pose_from_result(res, cov, stamp=inp.stamp, frame_id=inp.frame_id))
        self._publish_diag(diagnostic_from_result(res, self.get_name(), level, stamp=inp.stamp,
                                                  queue_dropped=self.stats().queue_dropped,
                                                  focal_px=self._focal_px(inp, cfg)))
        self._count("published" if publish else "failed" if level == ERROR else "unpublished")
        self._answered()

    def _fail(self, inp: Input, cfg: SolveConfig, reason: str, status: str) -> None:
        self._count("failed")
        self._publish_error(reason, inp.stamp, status, len(inp.f1), cfg.method)

    def _answered(self) -> None:
        with self._lock:
            self._last_answer = time.monotonic()

    def _on_worker_error(self, job: Job, exc: BaseException) -> None:
        """_process raised (e.g. while building the pose message): report, keep serving."""
        self._count("failed")
        self._publish_error(f"processing raised {exc!r}", None, "solver_failure", 0, job.config.method)

    def _publish_error(self, reason: str, stamp, status: str, num_pairs: int, method: str) -> None:
        self.get_logger().warning(f"{status}: {reason}", throttle_duration_sec=5.0)
        self._publish_diag(diagnostic_error(self.get_name(), reason, status=status, stamp=stamp,
                                            queue_dropped=self.stats().queue_dropped,
                                            num_pairs=num_pairs, method=method))
        self._answered()

    def _publish_diag(self, status) -> None:
        self._diag_pub.publish(diagnostic_array(status, self.get_clock().now().to_msg()))


def _reraise(exc: BaseException):
    raise exc


# ------------------------------------------------------------------------------------------- main
def main(args=None) -> int:
    """relpose_node: spin until SIGINT/SIGTERM, bounded shutdown (see destroy_node); exit code 0."""
    single_threaded_blas()  # in-process solves (solver_process false)
    return run_node(RelPoseNode, "relpose_node", args)


if __name__ == "__main__":
    sys.exit(main())
