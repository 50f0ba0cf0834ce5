"""`relpose_batch bench`: batch throughput on synthetic pairs (local pool at 1, 2, ... workers side
by side; optionally Ray's per-task overhead and a Ray run) and the projection of a large run.

Projection (on paper): with per-pair worker time c, per-task overhead o, chunk size k and C cores,
the workers need P (c + o / k) / C seconds for P pairs, and the driver, which submits each chunk
and writes its file, needs (P / k) d, d its measured time per chunk; the wall time is about the
larger of the two.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from relpose_ros.batch.config import load_params
from relpose_ros.batch.engines import LocalEngine, RayEngine
from relpose_ros.batch.runner import DEFAULT_CHUNK_SIZE, run_batch
from relpose_ros.batch.sources import ListSource
from relpose_ros.batch.synthetic_db import bearing_tasks, instances


def add_arguments(p) -> None:
    p.add_argument("--pairs", type=int, default=2000, help="synthetic pairs per run (default %(default)s)")
    p.add_argument("--workers-list", type=int, nargs="+", default=[1, 2], help="local pool sizes to compare")
    p.add_argument("--num-points", type=int, default=100, help="matches per pair (default %(default)s)")
    p.add_argument("--outlier-ratio", type=float, default=0.2, help="outlier fraction (default %(default)s)")
    p.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    p.add_argument("--repeats", type=int, default=1,
                   help="rounds over --workers-list, interleaved (1 2 1 2 ...); medians reported")
    p.add_argument("--params-file", default=None, help="node parameter YAML (default: config/relpose.yaml)")
    p.add_argument("--ray", action="store_true", help="also measure Ray's per-task overhead and a Ray run")
    p.add_argument("--ray-tasks", type=int, default=400, help="empty tasks for the overhead (default %(default)s)")
    p.add_argument("--project-pairs", type=float, default=1e6, help="projection: pairs (default 1e6)")
    p.add_argument("--project-cores", type=int, default=100, help="projection: cores (default 100)")
    p.add_argument("--json", default=None, help="write the figures to this JSON file")
    p.add_argument("--no-progress", action="store_true")


def main(a) -> int:
    if a.pairs < 1 or min(a.workers_list) < 1 or a.chunk_size < 1 or a.repeats < 1:
        raise ValueError("--pairs, --workers-list, --chunk-size and --repeats must be >= 1")
    params = load_params(a.params_file)
    t0 = time.perf_counter()
    source = ListSource(bearing_tasks(instances(a.pairs, num_points=a.num_points, outlier_ratio=a.outlier_ratio)),
                        name=f"synthetic:{a.pairs}")
    print(f"{a.pairs} synthetic pairs (N {a.num_points}, {100 * a.outlier_ratio:.0f}% outliers, "
          f"method {params.method}, robust {params.robust}) built in {time.perf_counter() - t0:.1f} s")
    out = {"pairs": a.pairs, "num_points": a.num_points, "outlier_ratio": a.outlier_ratio,
           "chunk_size": a.chunk_size, "params": json.loads(params.to_json()), "local": {}}
    with tempfile.TemporaryDirectory(prefix="relpose_batch_bench_") as tmp:
        runs = {w: [] for w in a.workers_list}
        for r in range(a.repeats):
            for w in a.workers_list:
                load = os.getloadavg()[0]
                s = _timed_run(source, Path(tmp) / f"local{w}", LocalEngine(w), params, a)
                s["load_average_before"] = load
                runs[w].append(s)
                print(f"round {r + 1}, local, {w} worker(s) (load average {load:.1f} before): "
                      f"{s['pairs_per_s']:.1f} pairs/s "
                      f"({s['pairs_per_s_per_core']:.1f} per core), worker time per pair mean "
                      f"{1e3 * s['mean_time_per_pair_s']:.2f} ms (CPU {1e3 * s['mean_cpu_per_pair_s']:.2f} ms); "
                      f"by status {s['by_status']}", flush=True)
        for w, ss in runs.items():
            med = sorted(ss, key=lambda s: s["pairs_per_s"])[len(ss) // 2]
            out["local"][w] = {**med, "pairs_per_s_all": [s["pairs_per_s"] for s in ss]}
        base = out["local"][a.workers_list[0]]["pairs_per_s"]
        for w in a.workers_list[1:]:
            ratios = [x["pairs_per_s"] / y["pairs_per_s"] for x, y in zip(runs[w], runs[a.workers_list[0]])]
            out[f"speedup_{w}_vs_{a.workers_list[0]}"] = out["local"][w]["pairs_per_s"] / base
            out[f"speedup_{w}_vs_{a.workers_list[0]}_per_round"] = ratios
            print(f"speedup {a.workers_list[0]} -> {w} workers (medians): "
                  f"{out['local'][w]['pairs_per_s'] / base:.2f}x; "
                  f"per round {', '.join(f'{x:.2f}x' for x in ratios)}")
        if a.ray:
            out["ray"] = _ray_figures(source, Path(tmp) / "ray", params, a)
    out["projection"] = project(out, a)
    print(_projection_text(out["projection"]))
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1, sort_keys=True, default=str))
    return 0


def _timed_run(source, out, engine, params, a) -> dict:
    import resource

    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    s = run_batch(source, out, engine, params, chunk_size=a.chunk_size, force=True, progress=not a.no_progress)
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    chunks = -(-s["this_run_pairs"] // a.chunk_size)
    s["driver_cpu_per_chunk_s"] = ((cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)) / chunks
    return s


def _ray_figures(source, out, params, a) -> dict:
    """Per-task overhead of empty tasks (payload by reference, results by ray.wait), then a Ray run."""
    import ray

    workers = max(a.workers_list)
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}})
    try:
        noop = ray.remote(num_cpus=1)(_noop)
        ray.get([noop.remote(ray.put(0)) for _ in range(2 * workers)])  # warm the worker pool
        payload = source.tasks[:a.chunk_size]
        t0 = time.perf_counter()
        pending = [noop.remote(ray.put(payload)) for _ in range(a.ray_tasks)]
        while pending:
            _, pending = ray.wait(pending, num_returns=1)
        wall = time.perf_counter() - t0
        overhead = wall * workers / a.ray_tasks
        print(f"ray: {a.ray_tasks} empty tasks carrying one chunk each: {1e3 * overhead:.2f} ms per task per CPU")
        s = _timed_run(source, out, RayEngine(None, workers), params, a)
        print(f"ray, {workers} CPUs: {s['pairs_per_s']:.1f} pairs/s ({s['pairs_per_s_per_core']:.1f} per core)")
        return {"task_overhead_s": overhead, "run": s}
    finally:
        if ray.is_initialized():
            ray.shutdown()


def _noop(x):
    return len(x) if hasattr(x, "__len__") else x


def project(fig: dict, a) -> dict:
    """Wall time of project_pairs on project_cores from the measured per-pair and per-chunk costs."""
    one = fig["local"][min(fig["local"])]
    c = one["mean_time_per_pair_s"]
    o = fig.get("ray", {}).get("task_overhead_s", 0.0)
    d = fig.get("ray", {}).get("run", one)["driver_cpu_per_chunk_s"]
    P, C, k = a.project_pairs, a.project_cores, a.chunk_size
    workers_s = P * (c + o / k) / C
    driver_s = P / k * d
    return {"pairs": P, "cores": C, "chunk_size": k, "per_pair_s": c, "task_overhead_s": o,
            "driver_per_chunk_s": d, "workers_bound_s": workers_s, "driver_bound_s": driver_s,
            "wall_s": max(workers_s, driver_s)}


def _projection_text(p: dict) -> str:
    return (f"projection: {p['pairs']:.0f} pairs on {p['cores']} cores, chunks of {p['chunk_size']}: workers "
            f"{p['pairs']:.0f} x ({1e3 * p['per_pair_s']:.2f} ms + {1e3 * p['task_overhead_s']:.2f} ms / "
            f"{p['chunk_size']}) / {p['cores']} = {p['workers_bound_s']:.0f} s; driver "
            f"{p['pairs'] / p['chunk_size']:.0f} chunks x {1e3 * p['driver_per_chunk_s']:.2f} ms = "
            f"{p['driver_bound_s']:.0f} s; wall ~ {p['wall_s'] / 60:.1f} min")
