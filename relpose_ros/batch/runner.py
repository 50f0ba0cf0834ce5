"""A batch run: source -> chunks -> engine -> result store, with progress and a final summary."""
from __future__ import annotations

import time
from collections import Counter

import numpy as np

from relpose_ros import __version__
from relpose_ros.batch.config import SolveParams
from relpose_ros.batch.sources import num_chunks
from relpose_ros.batch.store import ResultStore
from relpose_ros.progress import RateProgress

DEFAULT_CHUNK_SIZE = 64


def run_batch(source, out, engine, params: SolveParams, chunk_size: int = DEFAULT_CHUNK_SIZE,
              force: bool = False, progress: bool = True) -> dict:
    """Solve every pair of source not finished in out; returns the summary (also in the manifest)."""
    if chunk_size < 1:
        raise ValueError("--chunk-size must be >= 1")
    store = ResultStore(out)
    try:
        done = store.open({"source_kind": source.kind, "source_path": str(source.path),
                           "source_fingerprint": source.fingerprint, "num_pairs": source.num_pairs,
                           "chunk_size": chunk_size, "num_chunks": num_chunks(source.num_pairs, chunk_size),
                           "params": params.to_json(), "package_version": __version__}, force=force)
        todo = source.num_pairs - sum(_chunk_len(k, chunk_size, source.num_pairs) for k in done)
        bar = RateProgress(todo, label=f"relpose_batch {engine.name}", enabled=progress)
        t0 = time.perf_counter()
        new = 0
        for k, rows in engine.run(source.chunks(chunk_size, skip=done), params):
            store.write_chunk(k, rows)
            new += len(rows)
            bar.update(len(rows))
        bar.close()
        wall = time.perf_counter() - t0
        summary = summarize(store.read_table(), new, wall, engine.num_workers(), len(done))
        store.finalize(summary)
        return summary
    finally:
        store.close()


def summarize(table, new_pairs: int, wall_s: float, workers: int, resumed_chunks: int = 0) -> dict:
    """Counts by status, certified fraction, time per pair, throughput of this run."""
    status = table.column("status").to_pylist()
    n = len(status)
    task_t = np.asarray(table.column("task_time_s").to_pylist(), float)
    rate = new_pairs / wall_s if wall_s > 0 else 0.0
    return {"pairs": n, "by_status": dict(sorted(Counter(status).items())),
            "certified_fraction": float(np.mean(table.column("certified").fill_null(False).to_pylist())) if n else 0.0,
            "median_time_per_pair_s": float(np.median(task_t)) if n else None,
            "mean_time_per_pair_s": float(np.mean(task_t)) if n else None,
            "mean_cpu_per_pair_s": float(np.mean(table.column("task_cpu_s").to_numpy(zero_copy_only=False)))
            if n else None,
            "this_run_pairs": new_pairs, "this_run_wall_s": wall_s, "resumed_chunks": resumed_chunks,
            "workers": workers, "pairs_per_s": rate, "pairs_per_s_per_core": rate / max(1, workers)}


def format_summary(s: dict) -> str:
    lines = [f"pairs: {s['pairs']}  certified: {100 * s['certified_fraction']:.1f}%",
             "by status: " + ", ".join(f"{k} {v}" for k, v in s["by_status"].items())]
    if s["median_time_per_pair_s"] is not None:
        lines.append(f"time per pair: median {1e3 * s['median_time_per_pair_s']:.2f} ms, "
                     f"mean {1e3 * s['mean_time_per_pair_s']:.2f} ms (in the worker)")
    lines.append(f"this run: {s['this_run_pairs']} pairs in {s['this_run_wall_s']:.2f} s on {s['workers']} "
                 f"workers = {s['pairs_per_s']:.1f} pairs/s, {s['pairs_per_s_per_core']:.1f} pairs/s per core"
                 + (f" ({s['resumed_chunks']} chunks were already done)" if s["resumed_chunks"] else ""))
    return "\n".join(lines)


def _chunk_len(k: int, chunk_size: int, n: int) -> int:
    return max(0, min(chunk_size, n - k * chunk_size))
