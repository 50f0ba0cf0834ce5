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
