"""relpose_batch: certify every pair of a COLMAP database or a folder of bags (results as Parquet).

    relpose_batch colmap DB --out OUT [--write-two-view-geometries]
    relpose_batch bags DIR --out OUT
    relpose_batch bench --pairs 10000 --workers-list 1 2 [--ray]
common: --engine local|ray --address auto|HOST:PORT --workers N --chunk-size K --params-file YAML --force
"""
from __future__ import annotations

import argparse
import json
import sys

from relpose_ros.cli.common import CliError, run

PROG = "relpose_batch"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name, arg, text in (("colmap", "database", "COLMAP database (SQLite) with matches"),
                            ("bags", "folder", "folder of rosbag2 bags with /matches (or one bag)")):
        s = sub.add_parser(name, help=f"every pair of a {text}")
        s.add_argument(arg, help=text)
        _common(s)
        if name == "colmap":
            s.add_argument("--write-two-view-geometries", action="store_true",
                           help="fill the database's two_view_geometries from the results (E, F, inlier "
                                "matches, config, pose)")
    b = sub.add_parser("bench", help="throughput on synthetic pairs: 1 vs 2 workers, Ray task overhead")
    from relpose_ros.bench.batch_throughput import add_arguments

    add_arguments(b)
    return p


def _common(s) -> None:
    from relpose_ros.batch.engines import ENGINES
    from relpose_ros.batch.runner import DEFAULT_CHUNK_SIZE

    s.add_argument("--out", required=True, help="output folder (Parquet chunks + manifest.json)")
    s.add_argument("--engine", choices=ENGINES, default="local", help="local process pool (default) or ray")
    s.add_argument("--address", default=None, help="Ray cluster: auto or HOST:PORT (default: a local cluster)")
    s.add_argument("--workers", type=int, default=None, help="processes / Ray CPUs (default: one per core)")
    s.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="pairs per task (default %(default)s)")
    s.add_argument("--params-file", default=None, help="node parameter YAML (default: config/relpose.yaml)")
    s.add_argument("--force", action="store_true", help="discard previous results in --out and start again")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")


def _main(argv) -> int:
    a = parser().parse_args(argv)
    if a.command == "bench":
        from relpose_ros.bench.batch_throughput import main as bench_main

        return bench_main(a)
    from relpose_ros.batch.config import load_params
    from relpose_ros.batch.engines import make_engine
    from relpose_ros.batch.runner import format_summary, run_batch

    if a.workers is not None and a.workers < 1:
        raise CliError("--workers must be >= 1")
    if a.chunk_size < 1:
        raise CliError("--chunk-size must be >= 1")
    params = load_params(a.params_file)
    engine = make_engine(a.engine, a.workers, a.address)
    source = _source(a)
    try:
        summary = run_batch(source, a.out, engine, params, chunk_size=a.chunk_size, force=a.force,
                            progress=not a.no_progress)
    finally:
        source.close()
    if a.command == "colmap" and a.write_two_view_geometries:
        summary["two_view_geometries_written"] = _write_back(a.database, a.out)
    print(json.dumps(summary, indent=1) if a.json else format_summary(summary))
    if "two_view_geometries_written" in summary and not a.json:
        print(f"two_view_geometries: {summary['two_view_geometries_written']} rows written to {a.database}")
    return 0


def _source(a):
    if a.command == "colmap":
        from relpose_ros.batch.sources import ColmapSource

        return ColmapSource(a.database)
    from relpose_ros.batch.bag_source import BagSource

    return BagSource(a.folder)


def _write_back(database, out) -> int:
    from relpose_ros.batch.colmap_db import write_results
    from relpose_ros.batch.store import read_results
    from relpose_ros.batch.tasks import inlier_mask

    rows = read_results(out).select(["pair_id", "status", "R", "t", "inliers", "num_matches"]).to_pylist()
    return write_results(database, rows, [inlier_mask(r) for r in rows])


def main(argv=None) -> int:
    from relpose_ros.batch.bag_source import BagError
    from relpose_ros.batch.colmap_db import ColmapError
    from relpose_ros.batch.store import StoreError

    return run(PROG, _main, argv if argv is not None else sys.argv[1:],
               expected=(CliError, ValueError, OSError, BagError, ColmapError, StoreError))


if __name__ == "__main__":
    sys.exit(main())
