"""relpose_bench: one command line for the benchmarks; `relpose_bench SUBCOMMAND --help` per command.

    relpose_bench [sweep] --out DIR ...    # the seed's experiments (the default subcommand)
    relpose_bench fast --instances 200     # fast certifiable path: timing, certified fraction, soundness
    relpose_bench robust | node | sdp | table | tum-raw | pure-rotation | coverage | reliability ...

Every subcommand runs with single-threaded BLAS (threadpoolctl; `sdp` sets its own --blas-threads)
and reports bad input, missing files and Ctrl-C as one line `relpose_bench CMD: message` on stderr
(exit 2, or 130 when interrupted).
"""
from __future__ import annotations

import importlib
import sys

# name -> (module, one-line summary); modules are imported only when their command runs (node needs rclpy)
SUBCOMMANDS = {
    "sweep": ("relpose_ros.bench.cli", "synthetic sweeps and real bags against baselines and peers (default)"),
    "fast": ("relpose_ros.bench.fast_path", "fast path: time vs N against sdp and peers, certified %, soundness"),
    "robust": ("relpose_ros.bench.robust_modes", "ransac and gnc under outliers, pure rotation, time vs OpenCV"),
    "node": ("relpose_ros.bench.node_rate", "relpose_node over real DDS: latency and sustained input rate"),
    "sdp": ("relpose_ros.bench.sdp_timing", "the seed's SDP path per stage against a naive per-call cvxpy build"),
    "table": ("relpose_ros.bench.table", "per-setting table of docs/bench.md from two sweep CSVs"),
    "tum-raw": ("relpose_ros.bench.tum_raw", "TUM raw matches: ours (ransac) against OpenCV, in-process"),
    "pure-rotation": ("relpose_ros.bench.pure_rotation_flag", "pure-rotation flag rates at small N"),
    "frontend": ("relpose_ros.bench.frontend",
                 "camera front-end: frames/s at 640x480 (SIFT, ORB), accuracy on rendered images"),
    "reliability-node": ("relpose_ros.bench.reliability_ros",
                         "node watchdog, killed child, overload accounting (real DDS, node in its own process)"),
    "coverage": ("relpose_ros.bench.coverage", "calibration of the published covariance (1/2/3-sigma coverage)"),
    "reliability": ("relpose_ros.bench.reliability",
                    "adversarial labels: planar scenes, random bearings, heavy outliers (nothing wrong fused)"),
}
DEFAULT = "sweep"


def usage() -> str:
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: relpose_bench [SUBCOMMAND] [ARGS ...]   (SUBCOMMAND defaults to sweep)", "",
             "subcommands:"]
    lines += [f"  {name:{width}s}  {summary}" for name, (_, summary) in SUBCOMMANDS.items()]
    lines += ["", "relpose_bench SUBCOMMAND --help shows the options of one subcommand."]
    return "\n".join(lines)


def split(argv: list[str]) -> tuple[str, list[str]]:
    """(subcommand, its arguments): the first argument if it names one, else the default."""
    if argv and argv[0] in SUBCOMMANDS:
        return argv[0], argv[1:]
    return DEFAULT, argv


def run(name: str, args: list[str]) -> int:
    """Run one subcommand under the shared error wrapper (and BLAS limit unless it sets its own)."""
    from threadpoolctl import threadpool_limits

    try:
        module = importlib.import_module(SUBCOMMANDS[name][0])
        if getattr(module, "OWN_THREAD_LIMITS", False):
            return int(module.main(args) or 0)
        with threadpool_limits(1):
            return int(module.main(args) or 0)
    except KeyboardInterrupt:
        print(f"relpose_bench {name}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        print(f"relpose_bench {name}: {exc}", file=sys.stderr)
        return 2


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    return run(*split(argv))


if __name__ == "__main__":
    sys.exit(main())
