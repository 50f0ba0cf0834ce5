"""Per-input cost of the relpose node outside DDS: the callback and the worker's _process, called directly.

    ROS_DOMAIN_ID=92 .venv/bin/python experiments/node_overhead.py [--reps 300] [--profile]

N = 100 outlier-free (the node benchmark's input), default parameters (method auto, robust ransac).
Rows (medians per input, microseconds): _on_matches (the executor's callback: accounting, parameter
snapshot, queue), _process with the child solver and in-thread, the solve alone
(solve_relative_pose in this process), and _process with a trivial solve_fn returning a precomputed
result (message conversion, covariance, publishing, diagnostics: everything but the solve), and
the solver child's round trip (ProcessSolver.solve minus the solve_time_s the child measured). Each
_process row also gives the calling thread's CPU time per input (mean; wall time includes the wait
for the solver child).
--profile prints the cProfile top entries of the in-thread _process loop.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from msg_adapters.ros_messages import cloud_from_matches
from relpose_ros import single_threaded_blas
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.ros.node import Job, RelPoseNode


def _median_us(fn, reps: int) -> float:
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(t))


def _round_trip_us(inst, reps: int) -> float:
    """Median of ProcessSolver.solve wall time minus the child's own solve_time_s (pickling, pipes, wake-ups)."""
    from relpose_ros.ros.solver_process import ProcessSolver

    ps = ProcessSolver(spare=False)
    try:
        ps.wait_ready()
        extra = []
        for k in range(reps + 20):
            t0 = time.perf_counter()
            res = ps.solve(inst.f1, inst.f2, timeout=10.0, robust="ransac", weights=None, focal_px=None)
            if k >= 20:
                extra.append(time.perf_counter() - t0 - res.solve_time_s)
        return 1e6 * float(np.median(extra))
    finally:
        ps.close()


def _node(ctx, solver_process: bool, solve_fn=None) -> RelPoseNode:
    params = [Parameter("solver_process", value=solver_process)]
    return RelPoseNode(context=ctx, solve_fn=solve_fn, parameter_overrides=params)


def _time_node(node: RelPoseNode, label: str, raw: bytes, args) -> dict:
    """{label: median us of _process} (+ the callback's row and the profile for the in-thread node)."""
    cfg = node._config()

    def process():
        done = node._process(Job(raw, time.monotonic(), cfg))  # a completion with the solver child
        if done is not None:
            done()

    try:
        for _ in range(20):
            process()
        c0 = time.thread_time()
        rows = {label: _median_us(process, args.reps)}
        rows[f"{label}: this thread's CPU"] = 1e6 * (time.thread_time() - c0) / args.reps
        if label.endswith("in-thread"):
            info = {"source_timestamp": time.time_ns(), "publication_sequence_number": None}
            node._worker.stop()
            rows["_on_matches (callback)"] = _median_us(lambda: node._on_matches(raw, info), args.reps)
            if args.profile:
                prof = cProfile.Profile()
                prof.enable()
                for _ in range(args.reps):
                    process()
                prof.disable()
                pstats.Stats(prof).sort_stats("tottime").print_stats(25)
        return rows
    finally:
        node.destroy_node()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=300)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    single_threaded_blas()
    inst = make_instance(0, num_points=100)
    raw = serialize_message(cloud_from_matches(inst.f1, inst.f2, frame_id="cam1"))
    ctx = Context()
    rclpy.init(context=ctx)
    rows = {}
    try:
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac")
        rows["solve alone (in this process)"] = _median_us(
            lambda: solve_relative_pose(inst.f1, inst.f2, robust="ransac"), args.reps)
        for label, proc, fn in (("_process, child solver", True, None), ("_process, in-thread", False, None),
                                ("_process, trivial solve_fn", False, lambda *a, **k: res)):
            rows.update(_time_node(_node(ctx, proc, fn), label, raw, args))
        rows["child round trip beyond its solve"] = _round_trip_us(inst, args.reps)
    finally:
        rclpy.shutdown(context=ctx)
    for k, v in rows.items():
        print(f"{k:34s} {v:9.0f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
