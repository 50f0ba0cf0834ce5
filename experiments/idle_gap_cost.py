"""CPU time of the same per-input work run back to back and after an idle gap (sleep) before each input.

    ROS_DOMAIN_ID=94 .venv/bin/python experiments/idle_gap_cost.py [--reps 300] [--gaps 0 0.5 1 3 10]

Two pieces of work, N = 100 outlier-free, seed 1 (the node benchmark's input): the node worker's
per-input Python with a precomputed result (RelPoseNode._process and its completion: decode,
validate, messages, publishing; no solve), and the default robust solve alone
(solve_relative_pose(..., robust="ransac")). For each gap (ms of time.sleep before every input,
rounds in turn) the calling thread's CPU time per input (time.thread_time, medians over the
inputs). Code that waits for another process between inputs, as the node's worker waits for its
solver child and the child for its next request, pays the gapped figure.
"""
from __future__ import annotations

import argparse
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


def _cpu_per_call(fn, gap_s: float, reps: int) -> float:
    """Median thread CPU time [us] of fn() with time.sleep(gap_s) before each call."""
    t = []
    for _ in range(reps):
        if gap_s > 0:
            time.sleep(gap_s)
        c0 = time.thread_time()
        fn()
        t.append(time.thread_time() - c0)
    return 1e6 * float(np.median(t))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=300)
    ap.add_argument("--gaps", type=float, nargs="+", default=[0.0, 0.5, 1.0, 3.0, 10.0], help="ms")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    single_threaded_blas()
    inst = make_instance(1, num_points=100)
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac")
    raw = serialize_message(cloud_from_matches(inst.f1, inst.f2, frame_id="cam1"))
    ctx = Context()
    rclpy.init(context=ctx)
    node = RelPoseNode(context=ctx, solve_fn=lambda *a, **k: res,
                       parameter_overrides=[Parameter("solver_process", value=False)])
    cfg = node._config()

    def node_work():
        done = node._process(Job(raw, time.monotonic(), cfg))
        if done is not None:
            done()

    work = {"node worker, precomputed result": node_work,
            "robust solve alone": lambda: solve_relative_pose(inst.f1, inst.f2, robust="ransac")}
    rows = {(w, g): [] for w in work for g in args.gaps}
    try:
        for fn in work.values():
            for _ in range(20):
                fn()
        for _ in range(args.rounds):
            for w, fn in work.items():
                for g in args.gaps:
                    rows[(w, g)].append(_cpu_per_call(fn, g / 1000.0, args.reps))
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    print("| work | " + " | ".join(f"gap {g:g} ms" for g in args.gaps) + " |")
    print("|---|" + "---|" * len(args.gaps))
    for w in work:
        base = np.median(rows[(w, args.gaps[0])])
        cells = [f"{np.median(rows[(w, g)]):.0f} us ({np.median(rows[(w, g)]) / base:.2f}x)" for g in args.gaps]
        print(f"| {w} | " + " | ".join(cells) + " |")
    print(f"(thread CPU per input, median over {args.reps} inputs, median of {args.rounds} rounds; "
          f"x: against gap {args.gaps[0]:g} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
