"""Node reliability figures over real DDS, relpose_node in its own process (as deployed).

    .venv/bin/python -m relpose_ros.bench.reliability_ros [--domain 69] [--sizes 100 100000]

1. hung child: an SDP solve is in flight, the solver child gets SIGSTOP -> when the ERROR
   solver_timeout diagnostic arrives (vs solve_timeout), '<node>: state' diagnostics during the hang
   (count, largest gap, levels), the next input's answer time; then SIGSTOP again mid-solve and
   SIGTERM: the node's exit time.
2. killed child: SIGKILL of the idle child, and of the child right after an input was published ->
   time until that next input is answered (median / max over repeats).
3. overload: per N, the sustainable rate r (one input in flight), then inputs at factor x r:
   inputs == answered + queue_dropped (from the node's state diagnostic), inputs the node
   received vs lost in DDS, largest answer age (stamp -> diagnostic received) vs max_input_age,
   answers after the input stopped, node and solver-child RSS.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2

from msg_adapters.ros_messages import cloud_from_matches, diagnostic_values
from relpose_ros.data.synthetic import make_instance

NODE_EXE = Path(sys.executable).parent / "relpose_node"
NODE = "relpose"


# ------------------------------------------------------------------------------------- plumbing
class Probe:
    """Publishes raw matches with wall-clock stamps; records certificate and state diagnostics."""

    def __init__(self, domain_id: int):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("reliability_probe", context=self.ctx)
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(PointCloud2, "matches", QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.lock = threading.Lock()
        self.answers: dict[int, tuple[float, int, str]] = {}  # stamp ns -> (recv wall s, level, status)
        self.states: list[tuple[float, int, str, dict]] = []  # (recv wall s, level, message, values)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, keep_all)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def _on_diag(self, msg):
        now = time.time()
        with self.lock:
            for st in msg.status:
                level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                v = diagnostic_values(st)
                if st.name == f"{NODE}: state":
                    self.states.append((now, level, st.message, v))
                elif st.name == f"{NODE}: certificate" and v.get("stamp"):
                    sec, _, ns = v["stamp"].partition(".")
                    self.answers[int(sec) * 10**9 + int(ns)] = (now, level, v["status"])

    def send(self, raw: bytearray) -> int:
        """Stamp raw (CDR PointCloud2) with the wall clock and publish it; returns the stamp (ns)."""
        ns = time.time_ns()
        struct.pack_into("<iI", raw, 4, ns // 10**9, ns % 10**9)  # header.stamp after the CDR header
        self.pub.publish(bytes(raw))
        return ns

    def wait(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if pred():
                    return True
            time.sleep(0.005)
        with self.lock:
            return bool(pred())

    def last_state(self) -> dict:
        with self.lock:
            return self.states[-1][3] if self.states else {}

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def start_node(domain_id: int, *params: str) -> subprocess.Popen:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    cmd = [str(NODE_EXE), "--ros-args", "--log-level", "error"]
    for p in params:
        cmd += ["-p", p]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def stop_node(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def cloud(n: int, seed: int = 0) -> bytearray:
    inst = make_instance(seed, num_points=n, sigma_px=0.5)
    return bytearray(serialize_message(cloud_from_matches(inst.f1, inst.f2, frame_id="cam1")))


def warm_up(probe: Probe, raw, timeout=60.0) -> bool:
    """Resend until an answer comes back (discovery settled, solver child warm)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        k = probe.send(raw)
        if probe.wait(lambda k=k: k in probe.answers, 3.0):
            return probe.wait(lambda: bool(probe.states), 5.0)
    return False


def answer_time(probe: Probe, k: int, timeout: float = 30.0) -> float:
    """Seconds from stamp k to its answer (nan if none within timeout)."""
    if not probe.wait(lambda: k in probe.answers, timeout):
        return float("nan")
    return probe.answers[k][0] - k * 1e-9


# ------------------------------------------------------------------------------------ scenarios
def hung_child(domain: int, deadline: float) -> dict:
    proc = start_node(domain, "method:=sdp", "robust:=none", f"solve_timeout:={deadline}")
    probe = Probe(domain)
    try:
        raw = cloud(100)
        assert warm_up(probe, raw), "node did not answer"
        active = int(probe.last_state()["solver_pid"])
        n0 = len(probe.states)
        k = probe.send(raw)
        time.sleep(0.05)  # the SDP solve (~0.4 s) is in flight
        os.kill(active, signal.SIGSTOP)
        t_timeout = answer_time(probe, k, 3 * deadline + 10)
        status = probe.answers.get(k, (0, 0, "none"))[2]
        time.sleep(1.5)
        with probe.lock:
            during = [s for s in probe.states[n0:]]
        stamps = [s[0] for s in during]
        gaps = np.diff([k * 1e-9] + stamps) if stamps else [float("nan")]
        t_next = answer_time(probe, probe.send(raw))
        active = int(probe.last_state()["solver_pid"])
        probe.send(raw)
        time.sleep(0.05)
        os.kill(active, signal.SIGSTOP)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
        t_exit = time.monotonic() - t0
        time.sleep(0.2)
        left = [p for p in (active,) if Path(f"/proc/{p}").exists() and "Z" not in _stat(p)]
        return {"solve_timeout_s": deadline, "status": status, "timeout_answer_s": t_timeout,
                "state_diags_during": len(during), "state_max_gap_s": float(np.max(gaps)),
                "state_levels": sorted({s[1] for s in during}), "next_answer_s": t_next,
                "sigterm_exit_s": t_exit, "exit_code": rc, "children_left": len(left)}
    finally:
        probe.close()
        stop_node(proc)


def _stat(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "?"


def killed_child(domain: int, repeats: int) -> dict:
    proc = start_node(domain)
    probe = Probe(domain)
    try:
        raw = cloud(100)
        assert warm_up(probe, raw), "node did not answer"
        idle, busy = [], []
        for _ in range(repeats):
            time.sleep(2.5)  # the replacement spare has warmed up
            os.kill(int(probe.last_state()["solver_pid"]), signal.SIGKILL)
            time.sleep(0.05)
            idle.append(answer_time(probe, probe.send(raw)))
            time.sleep(2.5)
            pid = int(probe.last_state()["solver_pid"])
            k = probe.send(raw)
            os.kill(pid, signal.SIGKILL)  # while (or just before) it solves this input
            busy.append(answer_time(probe, k))
        return {"repeats": repeats, "idle_kill_next_answer_s": _summary(idle),
                "kill_in_flight_answer_s": _summary(busy),
                "respawns": probe.last_state().get("solver_respawns")}
    finally:
        probe.close()
        stop_node(proc)


def _summary(xs) -> dict:
    xs = [x for x in xs if x == x]
    return {"median": statistics.median(xs), "max": max(xs), "n": len(xs)} if xs else {}


def overload(domain: int, n: int, factor: float, duration: float, max_age: float,
             qos_depth: int | None = None) -> dict:
    params = [f"max_input_age:={max_age}"] + ([f"qos_depth:={qos_depth}"] if qos_depth else [])
    proc = start_node(domain, *params)
    probe = Probe(domain)
    rss = {"node": [], "child": []}
    stop_rss = threading.Event()

    def sample():
        while not stop_rss.is_set():
            rss["node"].append(rss_mb(proc.pid))
            rss["child"].extend(rss_mb(c) for c in children(proc.pid))
            time.sleep(0.1)

    try:
        raw = cloud(n)
        assert warm_up(probe, raw), "node did not answer"
        cycle = [answer_time(probe, probe.send(raw)) for _ in range(10)]
        rate = 1.0 / statistics.median(cycle)
        time.sleep(1.0)
        with probe.lock:
            probe.answers.clear()
        before = probe.last_state()
        rss_idle = rss_mb(proc.pid)
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        sent, t0 = [], time.monotonic()
        period = 1.0 / (factor * rate)
        while time.monotonic() - t0 < duration:
            sent.append(probe.send(raw))
            time.sleep(max(0.0, t0 + len(sent) * period - time.monotonic()))
        t_stop = time.time()
        sent_rate = len(sent) / (time.monotonic() - t0)
        probe.wait(lambda: False, 3 * max_age + 3.0)  # let everything in flight finish
        probe.wait(lambda: probe.states[-1][0] > time.time() - 0.1, 3.0)
        stop_rss.set()
        sampler.join()
        after = probe.last_state()
        got = {k: probe.answers[k] for k in sent if k in probe.answers}
        ages = [got[k][0] - k * 1e-9 for k in got]
        d = {key: int(after[key]) - int(before[key]) for key in
             ("received", "answered", "queue_dropped", "dropped_replaced", "dropped_stale", "dds_lost")}
        return {"N": n, "qos_depth": qos_depth or "default", "sustainable_hz": rate, "input_hz": sent_rate,
                "inputs": len(sent),
                "answered_seen": len(got), **d,
                "unaccounted": len(sent) - len(got) - d["queue_dropped"],
                "max_answer_age_s": max(ages) if ages else float("nan"),
                "answers_older_than_limit": sum(a > max_age for a in ages), "max_input_age_s": max_age,
                "last_answer_after_stop_s": max((g[0] for g in got.values()), default=t_stop) - t_stop,
                "rss_idle_mb": rss_idle, "rss_node_max_mb": max(rss["node"], default=float("nan")),
                "rss_child_max_mb": max(rss["child"], default=float("nan"))}
    finally:
        stop_rss.set()
        probe.close()
        stop_node(proc)


# ------------------------------------------------------------------------------------------ main
def _print(title: str, d: dict) -> None:
    print(f"\n## {title}")
    for k, v in d.items():
        print(f"  {k:28s} {v:.3f}" if isinstance(v, float) else f"  {k:28s} {v}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench reliability-node", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain", type=int, default=69)
    ap.add_argument("--deadline", type=float, default=2.0, help="solve_timeout of the hung-child run")
    ap.add_argument("--kills", type=int, default=5, help="repeats of the killed-child run")
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 100_000])
    ap.add_argument("--factor", type=float, default=10.0, help="overload: x the sustainable rate")
    ap.add_argument("--duration", type=float, default=5.0, help="overload: seconds of input")
    ap.add_argument("--max-age", type=float, default=1.0, help="max_input_age of the overload runs")
    ap.add_argument("--qos-depths", type=int, nargs="*", default=[0],
                    help="overload: qos_depth values to run (0 = the node's default)")
    ap.add_argument("--skip", nargs="*", default=[], choices=("hung", "killed", "overload"))
    ap.add_argument("--json", help="also write the figures here")
    a = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = {}
    if "hung" not in a.skip:
        out["hung_child"] = hung_child(a.domain, a.deadline)
        _print("hung child (SIGSTOP mid-solve), then SIGTERM with a stopped child", out["hung_child"])
    if "killed" not in a.skip:
        out["killed_child"] = killed_child(a.domain, a.kills)
        _print("killed child (SIGKILL)", out["killed_child"])
    if "overload" not in a.skip:
        for n in a.sizes:
            for depth in a.qos_depths:
                key = f"overload_N{n}" + (f"_depth{depth}" if depth else "")
                out[key] = overload(a.domain, n, a.factor, a.duration, a.max_age, depth or None)
                _print(f"overload {a.factor:g}x, N = {n}" + (f", qos_depth {depth}" if depth else ""), out[key])
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
