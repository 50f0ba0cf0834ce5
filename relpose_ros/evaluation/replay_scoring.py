"""Replay evaluation without ROS: pair node outputs with ground truth, summarize, report, plot.

Per input (one /matches message, keyed by stamp) the node answers with a pose and/or a certificate
diagnostic, or drops it (counted in queue_dropped). outcome per input:
  pose       a relative_pose arrived (errors are computed against ground truth)
  diagnostic no pose, but a diagnostic (ERROR: rejected/failed; WARN: uncertified, not published)
  dropped    nothing arrived and the node's drop counter accounts for it
  missing    nothing arrived and no drop accounts for it (replay exits nonzero)
certified_fraction = certified / inputs that were not dropped (the node's `certified`, which also
requires a non-degenerate status); tight_fraction = inputs whose reported gap is within the default
certificate tolerance (gap <= max(1e-9, 1e-6 cost)) whatever the status, over the same inputs.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from relpose_ros.certificate.bound import DEFAULT_ABS_TOL, is_certified
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


@dataclass(frozen=True)
class PairRow:
    index: int
    stamp_ns: int
    num_pairs: int
    outcome: str
    level: str
    status: str
    certified: bool
    rot_err_deg: float
    trans_err_deg: float
    gap: float
    relative_gap: float
    cost: float
    solve_time_ms: float
    message: str = ""


def _f(values: dict, key: str) -> float:
    try:
        return float(values.get(key, "nan"))
    except (TypeError, ValueError):
        return math.nan


def evaluate(frames, poses: dict, diags: dict, dropped: int) -> list[PairRow]:
    """frames: MatchFrames in publish order; poses: {stamp_ns: (R, t)};
    diags: {stamp_ns: (level int, values dict)}; dropped: the node's drop count."""
    budget = dropped
    rows = []
    for k, fr in enumerate(frames):
        pose, diag = poses.get(fr.stamp_ns), diags.get(fr.stamp_ns)
        if pose is not None:
            outcome = "pose"
        elif diag is not None:
            outcome = "diagnostic"
        elif budget > 0:
            outcome, budget = "dropped", budget - 1
        else:
            outcome = "missing"
        rows.append(_row(k, fr, pose, diag, outcome))
    return rows


def _row(k, fr, pose, diag, outcome) -> PairRow:
    level, values = diag if diag is not None else (None, {})
    rot = trans = math.nan
    if pose is not None and fr.R is not None:
        rot = rotation_angle_deg(pose[0], fr.R)
        if np.linalg.norm(pose[1]) > 0 and np.linalg.norm(fr.t) > 0:
            trans = direction_angle_deg(pose[1], fr.t)
    return PairRow(k, fr.stamp_ns, len(fr.f1), outcome, LEVEL_NAMES.get(level, "-"),
                   values.get("status", "-"), values.get("certified") == "true", rot, trans,
                   _f(values, "gap"), _f(values, "relative_gap"), _f(values, "cost"),
                   _f(values, "solve_time_ms"), values.get("message", ""))


def _stat(fn, xs):
    xs = [x for x in xs if math.isfinite(x)]
    return float(fn(xs)) if xs else math.nan


def is_tight(r: PairRow) -> bool:
    """Gap within the default certificate tolerance (independent of the degeneracy status)."""
    return math.isfinite(r.gap) and is_certified(r.cost, r.cost - r.gap)


def summarize(rows: list[PairRow], dropped: int) -> dict:
    solved = [r for r in rows if r.outcome != "dropped"]
    frac = (lambda n: n / len(solved) if solved else math.nan)
    rot, trans = [r.rot_err_deg for r in rows], [r.trans_err_deg for r in rows]
    return {
        "inputs": len(rows), "poses": sum(r.outcome == "pose" for r in rows),
        "diagnostic_only": sum(r.outcome == "diagnostic" for r in rows),
        "errors": sum(r.level == "ERROR" for r in rows), "dropped": dropped,
        "missing": sum(r.outcome == "missing" for r in rows),
        "certified": sum(r.certified for r in rows),
        "certified_fraction": frac(sum(r.certified for r in solved)),
        "tight_fraction": frac(sum(is_tight(r) for r in solved)),
        "statuses": {k: sum(r.status == k for r in solved) for k in sorted({r.status for r in solved})},
        "rot_err_deg_median": _stat(np.median, rot), "rot_err_deg_max": _stat(max, rot),
        "trans_err_deg_median": _stat(np.median, trans), "trans_err_deg_max": _stat(max, trans),
        "gap_median": _stat(np.median, [r.gap for r in rows]),
        "solve_time_ms_median": _stat(np.median, [r.solve_time_ms for r in rows]),
    }


def format_table(rows: list[PairRow]) -> str:
    head = (f"{'#':>3} {'stamp':>20} {'N':>5} {'outcome':<10} {'level':<5} {'status':<17} "
            f"{'rot°':>7} {'tdir°':>7} {'gap':>9} {'ms':>8}")
    lines = [head]
    for r in rows:
        lines.append(f"{r.index:>3} {r.stamp_ns / 1e9:>20.6f} {r.num_pairs:>5} {r.outcome:<10} "
                     f"{r.level:<5} {r.status:<17} {r.rot_err_deg:>7.3f} {r.trans_err_deg:>7.2f} "
                     f"{r.gap:>9.2e} {r.solve_time_ms:>8.1f}")
    return "\n".join(lines)


def format_summary(s: dict) -> str:
    return "\n".join([
        f"inputs {s['inputs']}  poses {s['poses']}  diagnostic-only {s['diagnostic_only']}  "
        f"ERROR {s['errors']}  dropped {s['dropped']}  missing {s['missing']}",
        f"rotation error deg: median {s['rot_err_deg_median']:.3f}  max {s['rot_err_deg_max']:.3f}",
        f"translation direction error deg: median {s['trans_err_deg_median']:.2f}  "
        f"max {s['trans_err_deg_max']:.2f}",
        f"certified {s['certified']}/{s['inputs'] - s['dropped']} "
        f"({100 * s['certified_fraction']:.1f}%)  median gap {s['gap_median']:.3g}  "
        f"median solve time {s['solve_time_ms_median']:.1f} ms",
        f"gap within tolerance {100 * s['tight_fraction']:.1f}%  statuses "
        + " ".join(f"{k}={v}" for k, v in s["statuses"].items()),
    ])


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def write_report(path, rows, summary, meta: dict) -> None:
    """JSON: {meta..., summary, pairs}; non-finite numbers become null."""
    doc = {**meta, "summary": summary, "pairs": [asdict(r) for r in rows]}
    with open(path, "w") as fh:
        json.dump(_clean(doc), fh, indent=1)


def write_plot(path, rows, title: str = "") -> None:
    """PNG: rotation/translation-direction errors and certificate gaps per pair."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = [r.index for r in rows]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(idx, [r.rot_err_deg for r in rows], "o-", label="rotation error")
    a1.plot(idx, [r.trans_err_deg for r in rows], "s-", label="translation direction error")
    a1.set_ylabel("deg")
    a1.set_yscale("symlog", linthresh=0.1)
    a1.legend()
    a1.set_title(title)
    gaps = np.array([r.gap for r in rows])
    cert = np.array([r.certified for r in rows])
    a2.semilogy(idx, np.abs(gaps), "k.-", label="|gap|")
    a2.semilogy(np.array(idx)[~cert], np.abs(gaps[~cert]), "rx", label="not certified")
    a2.axhline(DEFAULT_ABS_TOL, color="gray", ls="--", lw=1, label="abs tolerance")
    a2.set_xlabel("pair")
    a2.set_ylabel("certificate gap")
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
