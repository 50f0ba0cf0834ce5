"""relpose_bench subcommands: the command list, two cheap subcommands end to end, the error wrapper."""
import re
import subprocess
import sys

import pytest

from relpose_ros.bench import commands

NUMBER = r"[-+]?\d+(?:\.\d+)?"


def bench(*args, timeout=300):
    """relpose_bench ARGS in a child process (what the console script runs)."""
    return subprocess.run([sys.executable, "-m", "relpose_ros.bench.commands", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_help_lists_every_subcommand_with_one_line():
    out = bench("--help")
    assert out.returncode == 0
    listed = dict(re.findall(r"^  (\S+) +(\S.*)$", out.stdout, flags=re.M))
    assert set(listed) == set(commands.SUBCOMMANDS)
    assert {"sweep", "fast", "robust", "node", "sdp", "table", "tum-raw", "pure-rotation", "reliability"} <= set(listed)
    for name in ("fast", "table", "pure-rotation"):  # each subcommand's own parser names itself
        sub = bench(name, "--help")
        assert sub.returncode == 0 and sub.stdout.startswith(f"usage: relpose_bench {name} ")


@pytest.mark.parametrize("argv, name, rest", [
    (["fast", "--instances", "2"], "fast", ["--instances", "2"]),
    (["--out", "DIR", "--quick"], "sweep", ["--out", "DIR", "--quick"]),  # no subcommand: the sweep
    (["tum-raw"], "tum-raw", []),
])
def test_split_routes_to_the_subcommand_or_the_sweep(argv, name, rest):
    assert commands.split(argv) == (name, rest)


def test_pure_rotation_prints_its_rates():
    out = bench("pure-rotation", "--instances", "2", "--no-progress")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    pattern = (rf"^(.+?) +flagged pure_rotation (\d+)/2 \(({NUMBER})%\); "
               rf"certified \(with a translation\) (\d+)/2 \(({NUMBER})%\)$")
    rows = [re.match(pattern, ln) for ln in lines]
    assert len(rows) == 5 and all(rows), lines
    assert [m.group(1) for m in rows][:2] == ["pure rotation, N=10", "pure rotation, N=30"]
    for m in rows:
        assert 0 <= int(m.group(2)) <= 2 and float(m.group(3)) == pytest.approx(50.0 * int(m.group(2)))


def test_fast_prints_certified_fractions():
    out = bench("fast", "--instances", "2", "--sdp-instances", "0", "--timing-instances", "0",
                "--soundness", "0", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "## Certified fraction" in out.stdout
    rows = re.findall(rf"^- (.+?): fast alone (\d+)/2 \(({NUMBER})%\)", out.stdout, flags=re.M)
    assert [r[0] for r in rows] == ["seed default (0.5 px, N=10, FOV 100)", "hard (2 px, N=8, FOV 60)"]
    assert all(float(pct) == pytest.approx(50.0 * int(k)) for _, k, pct in rows)


def test_errors_are_one_line_with_the_subcommand():
    out = bench("table", "/nonexistent/a.csv", "/nonexistent/b.csv")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [out.stderr.strip()]  # one line, no traceback
    assert out.stderr.startswith("relpose_bench table: ") and "/nonexistent/a.csv" in out.stderr


def test_node_bench_client_rewrites_and_reads_the_stamp_of_serialized_messages():
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    from msg_adapters.ros_messages import cloud_from_matches
    from relpose_ros.bench.node_rate import stamp_key, with_stamp
    from relpose_ros.data.synthetic import make_instance

    inst = make_instance(1, num_points=12)
    raw = serialize_message(cloud_from_matches(inst.f1, inst.f2, frame_id="cam1"))
    msg = deserialize_message(with_stamp(raw, 7, 123456789), PointCloud2)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 123456789, "cam1")
    assert bytes(msg.data) == bytes(deserialize_message(raw, PointCloud2).data)
    pose = PoseWithCovarianceStamped()
    pose.header.stamp = Time(sec=3, nanosec=42)
    assert stamp_key(serialize_message(pose)) == 3 * 10**9 + 42


def test_node_bench_sustained_rate_is_the_highest_rate_that_keeps_up(monkeypatch):
    from relpose_ros.bench import node_rate

    def drive(c, msg, rate, duration):  # a node that poses up to 115 inputs/s
        sent = int(rate * duration)
        got = min(sent, int(115 * duration))
        return sent, got, sent - got, min(rate, 115.0), 1.0

    monkeypatch.setattr(node_rate, "drive", drive)
    rate, (sent, got, dropped) = node_rate.sustained(None, b"", 100.0, 1000.0, 10.0)
    assert rate == pytest.approx(110.0) and got == sent and dropped == 0  # 121 Hz falls behind
    rate, (sent, got, dropped) = node_rate.sustained(None, b"", 200.0, 1000.0, 10.0)
    assert rate == pytest.approx(200.0 / 1.1**6) and got == sent  # the first rate fails: searched downwards
    rate, (sent, got, dropped) = node_rate.sustained(None, b"", 500.0, 1000.0, 10.0)
    assert rate == pytest.approx(500.0 / 1.1**7) and got < sent  # none down to half: the lowest, its counts


def test_coverage_prints_one_pair_of_rows_per_grid_cell(tmp_path):
    png = tmp_path / "coverage.png"
    out = bench("coverage", "--instances", "2", "--grids", "narrow_fov", "--no-progress", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    rows = re.findall(r"^\| (FOV \d+°, \d+% out) \| (\d) \((\d)\) \| (published|epipolar) \|", out.stdout, flags=re.M)
    cells = [f"FOV {f}°, {o}% out" for o in (0, 30) for f in (20, 30, 40)]
    assert [r[0] for r in rows] == [c for c in cells for _ in range(2)]
    assert all(int(n) + int(k) == 2 for _, n, k, _ in rows)
    assert png.stat().st_size > 1000
    bad = bench("coverage", "--grids", "nope", "--instances", "1")
    assert bad.returncode != 0 and "unknown accuracy grid" in bad.stderr
