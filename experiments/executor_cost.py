"""CPU per message a subscriber spends with rclpy's SingleThreadedExecutor against its EventsExecutor.

    ROS_DOMAIN_ID=93 .venv/bin/python experiments/executor_cost.py [--rate 800] [--seconds 5]

A publisher process sends serialized `matches` clouds (N = 100) at --rate for --seconds; a
subscriber process (raw subscription, a one-argument callback, each executor in turn) counts
them and reports its own CPU time (all threads, DDS included) per message taken. This is what the
node benchmark's client paid per message before it moved to the EventsExecutor (docs/node.md).
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time

CHILD = "sub"


def publisher(rate: float, seconds: float) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import PointCloud2

    from msg_adapters.ros_messages import cloud_from_matches
    from relpose_ros.data.synthetic import make_instance

    rclpy.init()
    node = rclpy.create_node("executor_cost_pub")
    pub = node.create_publisher(PointCloud2, "executor_cost", QoSProfile(depth=100,
                                                                        reliability=ReliabilityPolicy.RELIABLE))
    inst = make_instance(1, num_points=100)
    raw = serialize_message(cloud_from_matches(inst.f1, inst.f2, frame_id="cam1"))
    time.sleep(2.0)  # discovery
    end, nxt = time.perf_counter() + seconds, time.perf_counter()
    while time.perf_counter() < end:
        pub.publish(raw)
        nxt += 1.0 / rate
        time.sleep(max(0.0, nxt - time.perf_counter()))
    node.destroy_node()
    rclpy.shutdown()


def subscriber(kind: str, seconds: float) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    rclpy.init()
    node = rclpy.create_node("executor_cost_sub")
    count = [0]
    node.create_subscription(PointCloud2, "executor_cost", lambda raw: count.__setitem__(0, count[0] + 1),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor(context=node.context)
    else:
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    start, end = None, time.perf_counter() + seconds + 4.0
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.1)
        if start is None and count[0]:
            start, first = resource.getrusage(resource.RUSAGE_SELF), count[0]
    stop = resource.getrusage(resource.RUSAGE_SELF)
    n = count[0] - first if start else 0
    cpu = (stop.ru_utime + stop.ru_stime) - (start.ru_utime + start.ru_stime) if start else 0.0
    print(f"{kind:7s} executor: {n} messages, {1e6 * cpu / max(n, 1):.0f} us of subscriber CPU per message")
    node.destroy_node()
    rclpy.shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=800.0)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--role", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--kind", default="single", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == CHILD:
        subscriber(args.kind, args.seconds)
        return 0
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for kind in ("single", "events"):
        sub = subprocess.Popen([sys.executable, __file__, "--role", CHILD, "--kind", kind, "--seconds",
                                str(args.seconds)])
        time.sleep(1.0)
        publisher(args.rate, args.seconds)
        sub.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
