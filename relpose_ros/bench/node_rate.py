"""End-to-end benchmark of relpose_node over real DDS (node in its own process, as deployed).

Per method: latency publish -> pose received (N = 100, one message in flight, median; next to it the
median solve_time_ms the node reports, so latency - solve = node + DDS overhead), then at N = 100
and N = 1000 the input rate the node sustains: first the throughput under saturation (inputs
published at twice the one-in-flight rate per solver worker, queue_size 1, so the node always has
work), then the sustained rate: input rates from 0.8x that throughput up in steps of SUSTAIN_STEP,
each for one phase, the highest at which at least SUSTAINED_FRACTION of the inputs got a pose (the
rest dropped and counted; the check column prints its counts), or, when 0.8x already falls behind,
the first rate below it that keeps up. Saturation understates the
sustained rate: the inputs the node drops still cost it their callback. The client stays cheap
while driving (Client), so that the node's processes get the cores. Figures are medians / rates
on this machine.

    relpose_bench node [--methods sdp auto 8pt] [--duration 5] [--domain 39]
"""
from __future__ import annotations

import argparse
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2

from msg_adapters.ros_messages import cloud_from_matches, diagnostic_values
from relpose_ros.core import METHODS
from relpose_ros.data.synthetic import make_instance

NODE_EXE = Path(sys.executable).parent / "relpose_node"
SUSTAINED_FRACTION = 0.99  # of the inputs posed at a sustained rate
SUSTAIN_STEP = 1.1  # ratio between the input rates tried
SUSTAIN_FLOOR = 0.5  # lowest rate tried, x the first


class Client:
    """Publishes matches, records when each pose (by stamp) arrives and the node's drop counter.

    Cheap while driving, so that the node gets the cores: inputs are published pre-serialized with
    the stamp written into the CDR bytes, poses are taken raw and only their stamp is read, and the
    diagnostics are kept raw and decoded after the phase (decode())."""

    def __init__(self, domain_id: int):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("bench_client", context=self.ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(PointCloud2, "matches", qos)
        self.arrived: dict[int, float] = {}
        self.solve_ms: dict[int, float] = {}
        self.dropped = 0
        self._diag_raw: list[bytes] = []
        self.node.create_subscription(PoseWithCovarianceStamped, "relative_pose", self._on_pose, qos, raw=True)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._diag_raw.append, qos, raw=True)
        self.executor = EventsExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.seq = 0

    def _on_pose(self, raw: bytes):
        self.arrived[stamp_key(raw)] = time.perf_counter()

    def decode(self) -> None:
        """Decode the diagnostics received so far: solve times by input stamp, the drop counter."""
        raws, self._diag_raw[:] = list(self._diag_raw), []
        for raw in raws:
            for st in deserialize_message(raw, DiagnosticArray).status:
                v = diagnostic_values(st)
                self.dropped = max(self.dropped, int(v.get("queue_dropped", 0)))
                if v.get("stamp"):
                    sec, ns = v["stamp"].split(".")
                    self.solve_ms[int(sec) * 10**9 + int(ns)] = float(v["solve_time_ms"])

    def has_solve_time(self, key: int) -> bool:
        """Whether the diagnostic of the input stamped key has arrived (decodes what has come)."""
        self.decode()
        return key in self.solve_ms

    def spin_for(self, seconds: float, until=lambda: False) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end and not until():
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.perf_counter())))

    def send(self, raw: bytes) -> int:
        """Publish a serialized matches message with the next sequence number as its stamp."""
        self.seq += 1
        self.pub.publish(with_stamp(raw, self.seq // 10**9, self.seq % 10**9))
        return self.seq

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def stamp_key(raw: bytes) -> int:
    """header.stamp (as sec * 1e9 + nanosec) of a serialized stamped message: CDR's 4-byte
    encapsulation header, then int32 sec and uint32 nanosec in the byte order it names."""
    sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return sec * 10**9 + nsec


def with_stamp(raw: bytes, sec: int, nanosec: int) -> bytes:
    """A serialized stamped message with header.stamp replaced (see stamp_key)."""
    return raw[:4] + struct.pack("<iI" if raw[1] == 1 else ">iI", sec, nanosec) + raw[12:]


def start_node(domain_id: int, method: str, solver_process: bool, robust: str, workers: int) -> subprocess.Popen:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    cmd = [str(NODE_EXE), "--ros-args", "-p", f"method:={method}", "-p", f"robust:={robust}", "-p",
           f"solver_process:={'true' if solver_process else 'false'}", "-p", f"solver_workers:={workers}",
           "--log-level", "warn"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, start_new_session=True)


def warm_up(c: Client, msg, timeout=60.0) -> bool:
    """Resend until a pose comes back (discovery settled, solver child imported)."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        k = c.send(msg)
        c.spin_for(3.0, until=lambda k=k: k in c.arrived)
        if k in c.arrived:
            return True
    return False


def latency(c: Client, msg, count: int, budget: float) -> tuple[float, float]:
    """Median publish -> pose latency and median solve_time_ms reported by the node (both in ms)."""
    samples, solve, end = [], [], time.perf_counter() + budget
    while len(samples) < count and time.perf_counter() < end:
        t0 = time.perf_counter()
        k = c.send(msg)
        c.spin_for(30.0, until=lambda k=k: k in c.arrived and c.has_solve_time(k))
        if k in c.arrived:
            samples.append(1e3 * (c.arrived[k] - t0))
            solve.append(c.solve_ms.get(k, float("nan")))
    return (float(np.median(samples)), float(np.median(solve))) if samples else (float("nan"),) * 2


def drive(c: Client, msg, rate: float, duration: float) -> tuple[int, int, int, float, float]:
    """Publish at `rate` for `duration`: (sent, posed, dropped, pose rate, median solve_time_ms)."""
    c.decode()
    sent, d0, t_next = [], c.dropped, time.perf_counter()
    end = t_next + duration
    while time.perf_counter() < end:
        if time.perf_counter() >= t_next:
            sent.append(c.send(msg))
            t_next += 1.0 / rate
        c.spin_for(max(0.0, min(t_next, end) - time.perf_counter()))
    c.spin_for(30.0, until=lambda: sent[-1] in c.arrived)  # the newest input is never dropped
    c.spin_for(0.5)
    c.decode()
    got = sorted(c.arrived[k] for k in sent if k in c.arrived)
    rate_out = (len(got) - 1) / (got[-1] - got[0]) if len(got) > 1 else float("nan")
    solve = [c.solve_ms[k] for k in sent if k in c.solve_ms]
    return len(sent), len(got), c.dropped - d0, rate_out, float(np.median(solve)) if solve else float("nan")


def sustained(c: Client, msg, start: float, max_rate: float, phase: float):
    """(rate, (sent, posed, dropped) at it): the highest input rate start x SUSTAIN_STEP^k (k = 0, 1, ...,
    up to max_rate) at which at least SUSTAINED_FRACTION of the inputs got a pose; when even the first
    rate fails, the rates below it (k = -1, -2, ..., down to SUSTAIN_FLOOR x start) until one keeps up,
    else the lowest tried with its counts (they show by how much it failed)."""
    best, rate = None, start
    while rate <= max_rate:
        sent, got, dropped, *_ = drive(c, msg, rate=rate, duration=phase)
        if got < SUSTAINED_FRACTION * sent:
            break
        best, rate = (rate, (sent, got, dropped)), rate * SUSTAIN_STEP
    rate = start
    while best is None and rate / SUSTAIN_STEP >= SUSTAIN_FLOOR * start:
        rate /= SUSTAIN_STEP
        sent, got, dropped, *_ = drive(c, msg, rate=rate, duration=phase)
        if got >= SUSTAINED_FRACTION * sent:
            best = (rate, (sent, got, dropped))
    return best or (rate, (sent, got, dropped))


def bench_method(args, method: str, solver_process: bool, msgs: dict) -> dict:
    proc = start_node(args.domain, method, solver_process, args.robust, args.workers)
    c = Client(args.domain)
    row = {"method": method + ("" if solver_process else " (in-thread solver)")}
    try:
        if not warm_up(c, msgs[100]):
            raise RuntimeError(f"no pose from relpose_node (method {method})")
        row["latency_ms_N100"], row["latency_solve_ms"] = latency(c, msgs[100], args.count,
                                                               args.duration * 2)
        phase = max(args.duration, 5e-3 * row["latency_ms_N100"])  # >= ~5 solves per phase
        for n in (100, 1000):
            warm_up(c, msgs[n])
            lat_n, _ = latency(c, msgs[n], 3, phase)
            # 2x the one-in-flight rate per worker: saturated, no waste
            flood = min(args.max_rate, 2e3 * args.workers / lat_n)
            *_, capacity, solve = drive(c, msgs[n], rate=flood, duration=phase)
            rate, (sent, got, dropped) = sustained(c, msgs[n], 0.8 * capacity, args.max_rate, phase)
            row[f"saturated_hz_N{n}"], row[f"rate_hz_N{n}"], row[f"solve_ms_N{n}"] = capacity, rate, solve
            row[f"check_N{n}"] = f"{rate:.1f} Hz: {got}/{sent} posed, {dropped} dropped"
    finally:
        c.close()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(30)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench node", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--duration", type=float, default=5.0, help="seconds per rate phase")
    ap.add_argument("--count", type=int, default=20, help="latency samples per method")
    ap.add_argument("--max-rate", type=float, default=1000.0, help="cap of the saturation input rate (Hz)")
    ap.add_argument("--domain", type=int, default=39)
    ap.add_argument("--no-in-thread", action="store_true", help="skip the in-thread solver row")
    ap.add_argument("--robust", default="none", choices=("none", "ransac", "gnc"),
                    help="node parameter robust (default none: the solver alone on outlier-free data)")
    ap.add_argument("--workers", type=int, default=1, help="node parameter solver_workers (concurrent solves)")
    ap.add_argument("--translation", type=float, default=None,
                    help="baseline |c| of the input in metres (0: a pure rotation); default: the seed's")
    ap.add_argument("--seed", type=int, default=0,
                    help="make_instance seed of the input (0: a 3.3 cm baseline at depth 1-8 m, where t is "
                         "weakly determined and the robust solve searches for a second basin; 1: 1.9 m)")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    insts = {n: make_instance(args.seed, num_points=n, translation=args.translation) for n in (100, 1000)}
    msgs = {n: serialize_message(cloud_from_matches(i.f1, i.f2, frame_id="cam1")) for n, i in insts.items()}
    runs = [(m, True) for m in args.methods] + ([] if args.no_in_thread else [("auto", False)])
    print(f"relpose_node end-to-end, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, input seed {args.seed}, "
          f"translation {args.translation}, solver_workers {args.workers}")
    print(f"{'method':28s} {'latency N=100':>14s} {'(solve)':>10s} {'sustained N=100':>16s} {'(saturated)':>12s}"
          f" {'sustained N=1000':>17s} {'(saturated)':>12s} {'(solve)':>10s}  posed at the sustained rate")
    for method, isolated in runs:
        r = bench_method(args, method, isolated, msgs)
        print(f"{r['method']:28s} {r['latency_ms_N100']:11.1f} ms {r['latency_solve_ms']:7.1f} ms "
              f"{r['rate_hz_N100']:13.1f} Hz {r['saturated_hz_N100']:9.1f} Hz "
              f"{r['rate_hz_N1000']:14.1f} Hz {r['saturated_hz_N1000']:9.1f} Hz {r['solve_ms_N1000']:7.1f} ms  "
              f"N=100 {r['check_N100']}; N=1000 {r['check_N1000']}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
