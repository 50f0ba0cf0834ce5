"""CPU time per input of each process (and each thread of the node) while relpose_node is driven at a
fixed input rate: where the machine's cores go besides the solve.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python experiments/node_cpu_split.py \
        [--rate 80] [--workers 1] [--duration 10] [--domain 74]

The node runs as deployed (its own process, default parameters, `relpose_bench node`'s start_node
and Client, N = 100 outlier-free input of seed 1); CPU times from /proc (utime + stime) over the
driven phase, divided by the inputs sent. Thread names are the kernel's (rclpy's executor runs in
the main thread, named after the executable; the worker thread has the same name, Fast DDS's
threads are dds.*).
"""
from __future__ import annotations

import argparse
import os
import time

from rclpy.serialization import serialize_message

from msg_adapters.ros_messages import cloud_from_matches
from relpose_ros.bench import node_rate
from relpose_ros.data.synthetic import make_instance

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(stat_path: str) -> float:
    fields = open(stat_path).read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _children(pid: int) -> list[int]:
    out = []
    for p in os.listdir("/proc"):
        try:
            if p.isdigit() and int(open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(p))
        except OSError:
            pass
    return out


def _threads(pid: int) -> dict:
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            name = open(f"/proc/{pid}/task/{tid}/comm").read().strip()
            out[f"{name} ({tid})"] = _cpu_s(f"/proc/{pid}/task/{tid}/stat")
        except OSError:
            pass
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=80.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--domain", type=int, default=74)
    args = ap.parse_args(argv)
    inst = make_instance(seed=1, num_points=100)
    msg = serialize_message(cloud_from_matches(inst.f1, inst.f2))
    proc = node_rate.start_node(args.domain, "auto", True, "ransac", args.workers)
    client = node_rate.Client(args.domain)
    try:
        if not node_rate.warm_up(client, msg):
            raise RuntimeError("no pose from relpose_node")
        time.sleep(2.0)
        pids = {"node": proc.pid, **{f"solver child {pid}": pid for pid in _children(proc.pid)},
                "bench client": os.getpid()}
        before = {k: _cpu_s(f"/proc/{p}/stat") for k, p in pids.items()}
        threads0, w0 = _threads(proc.pid), time.perf_counter()
        sent, got, dropped, _, solve_ms = node_rate.drive(client, msg, rate=args.rate, duration=args.duration)
        wall = time.perf_counter() - w0
        after, threads1 = {k: _cpu_s(f"/proc/{p}/stat") for k, p in pids.items()}, _threads(proc.pid)
    finally:
        client.close()
        proc.terminate()
        proc.wait(10)
    print(f"input {args.rate:g} Hz, solver_workers {args.workers}: {sent} sent, {got} posed, {dropped} dropped, "
          f"solve {solve_ms:.2f} ms (median, the node's report), {wall:.1f} s")
    print("| process / node thread | CPU [%] | CPU per input [ms] |\n|---|---|---|")
    rows = [(k, after[k] - before[k]) for k in pids]
    rows += [(f"  node thread {k}", threads1[k] - threads0[k]) for k in threads1 if k in threads0]
    for name, d in rows:
        if d > 0:
            print(f"| {name} | {100 * d / wall:.1f} | {1e3 * d / max(sent, 1):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
