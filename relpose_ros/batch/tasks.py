"""One pair -> one result row, through exactly the node's solve (its input rules and keywords).

A bad pair (too few matches, NaN, unsupported camera, solver exception) becomes a row with that
status and the reason in `error`; nothing here raises for a pair.
"""
from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass

import numpy as np

from relpose_ros import __version__
from relpose_ros.batch.config import SolveParams
from relpose_ros.process_setup import prepare_process
from relpose_ros.problem import subsample_indices
from relpose_ros.core import solve_relative_pose
from relpose_ros.problem import validate_bearings


@dataclass(frozen=True)
class PairTask:
    """Input of one pair. a, b: (M, 3) bearings, or (M, 2) pixels when cameras = (cam1, cam2) is
    given (objects with .bearings(pixels) and .focal_px, e.g. ColmapCamera)."""

    pair_id: int
    id1: int
    id2: int
    name1: str
    name2: str
    a: np.ndarray
    b: np.ndarray
    weights: np.ndarray | None = None
    cameras: tuple | None = None
    focal_px: float | None = None  # of bearing inputs (bags that store it); cameras give their own
    error: str | None = None  # the source could not build this pair's input (reported, not solved)


def task_bearings(task: PairTask):
    """(f1, f2, weights, focal_px or None, rows kept) of a task: matches whose finite pixels do not
    undistort (outside the model's valid region) are dropped."""
    if task.cameras is None:
        return (np.asarray(task.a, float), np.asarray(task.b, float), task.weights, task.focal_px,
                np.arange(len(task.a)))
    c1, c2 = task.cameras
    f1, f2 = c1.bearings(task.a), c2.bearings(task.b)
    finite_px = np.isfinite(task.a).all(axis=1) & np.isfinite(task.b).all(axis=1)
    failed = finite_px & ~(np.isfinite(f1).all(axis=1) & np.isfinite(f2).all(axis=1))
    keep = np.flatnonzero(~failed)
    w = None if task.weights is None else task.weights[keep]
    return f1[keep], f2[keep], w, 0.5 * (c1.focal_px + c2.focal_px), keep


def solve_pair(task: PairTask, params: SolveParams) -> dict:
    """The node's solve of one pair as a result row (see store.SCHEMA for the columns)."""
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"pair_id": int(task.pair_id), "id1": int(task.id1), "id2": int(task.id2),
           "name1": str(task.name1), "name2": str(task.name2), "num_matches": int(len(task.a))}
    try:
        if task.error is not None:
            raise ValueError(task.error)
        f1, f2, w, focal, keep = task_bearings(task)
        row.update(focal_px=focal, num_undistort_failed=len(task.a) - len(keep))
        if len(f1) < params.min_pairs:
            row.update(status="insufficient_data", error=f"{len(f1)} matches < min_pairs {params.min_pairs}")
        else:
            row.update(_solve(f1, f2, w, focal, params, keep, len(task.a)))
    except ValueError as exc:
        row.update(status="invalid_input", error=_line(exc))
    except Exception as exc:  # noqa: BLE001 - a solver failure is a row, never an abort
        row.update(status="solver_failure", error=f"{type(exc).__name__}: {_line(exc)}")
    row.update(task_time_s=time.perf_counter() - t0, task_cpu_s=time.process_time() - c0,
               worker=f"{socket.gethostname()}:{os.getpid()}",
               package_version=__version__, params=params.to_json())
    return row


def solve_chunk(chunk: int, tasks, params: SolveParams) -> tuple[int, list[dict]]:
    """Rows of one chunk of tasks, in task order."""
    prepare_process()
    rows = [solve_pair(t, params) for t in tasks]
    for r in rows:
        r["chunk"] = chunk
    return chunk, rows


def _solve(f1, f2, w, focal, params: SolveParams, rows: np.ndarray, num_matches: int) -> dict:
    """Solve the kept rows (indices into the task's matches) as the node does."""
    validate_bearings(f1, f2, w)  # the node rejects malformed input before solving
    n = len(f1)
    idx = subsample_indices(n, max(params.max_pairs, params.min_pairs) if params.max_pairs else 0)
    if idx is not None:
        f1, f2, w = f1[idx], f2[idx], None if w is None else w[idx]
    kw = params.solve_kwargs()
    if focal is not None:
        kw["focal_px"] = focal
    res = solve_relative_pose(f1, f2, weights=w, **kw)
    used = rows if idx is None else rows[idx]
    mask = np.zeros(num_matches, dtype=bool)
    if res.R is not None:
        mask[used if res.inliers is None else used[np.asarray(res.inliers, bool)]] = True
    geo = getattr(res, "geometric_cost", None)
    return {"status": res.status, "certified": bool(res.certified), "method": res.method,
            "error": res.info.get("error") if isinstance(res.info, dict) else None,
            "num_used": len(f1), "num_inliers": int(mask.sum()), "inliers": np.packbits(mask).tobytes(),
            "cost": _f(res.cost), "lower_bound": _f(res.lower_bound), "gap": _f(res.gap),
            "relative_gap": _f(res.relative_gap), "geometric_cost": _f(geo),
            "R": None if res.R is None else np.asarray(res.R, float).ravel().tolist(),
            "t": None if res.t is None else np.asarray(res.t, float).ravel().tolist(),
            "solve_time_s": float(res.solve_time_s)}


def inlier_mask(row: dict) -> np.ndarray:
    """Boolean mask over the pair's input matches from a row's packed `inliers`."""
    bits = row.get("inliers") or b""
    return np.unpackbits(np.frombuffer(bits, np.uint8), count=row["num_matches"]).astype(bool) \
        if bits else np.zeros(row["num_matches"], dtype=bool)


def _f(x):
    return None if x is None else float(x)


def _line(exc) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
