"""Threshold sweeps of the accuracy grids: every method at every inlier threshold, and each method at
its best threshold.

A user tunes each tool's threshold once for a kind of data, not per scene: the best threshold of a
method is the one with the lowest median pose error (max of rotation and t-direction error against
ground truth) over all rows of a grid (every cell and seed pooled), the same for every cell of that
grid. Ties go to the smaller threshold.
"""
from __future__ import annotations

import math

import numpy as np


def thresholds_of(rows) -> list[float]:
    """Distinct threshold_px values of rows, ascending."""
    return sorted({float(r["threshold_px"]) for r in rows})


def is_sweep(rows) -> bool:
    """True when rows hold more than one threshold (labels then carry the threshold)."""
    return len(thresholds_of(rows)) > 1


def variant_label(method: str, threshold_px: float) -> str:
    """'poselib @ 2 px'."""
    return f"{method} @ {float(threshold_px):g} px"


def labelled(rows) -> list[dict]:
    """Copies of rows whose method is the variant label (method @ threshold) when rows are a sweep."""
    if not is_sweep(rows):
        return list(rows)
    return [dict(r, method=variant_label(r["method"], r["threshold_px"])) for r in rows]


def variant_names(methods, rows) -> list[str]:
    """Display order of the variants: methods in the given order, thresholds ascending."""
    if not is_sweep(rows):
        return list(methods)
    return [variant_label(m, th) for m in methods for th in thresholds_of(rows)]


def median_pose_error(rows) -> float:
    """Median of pose_err_deg (failures are inf and count; NaN rows, without ground truth, do not)."""
    e = [float(r["pose_err_deg"]) for r in rows if not math.isnan(float(r["pose_err_deg"]))]
    return float(np.median(e)) if e else math.nan


def threshold_scores(rows, method: str) -> dict[float, float]:
    """threshold -> median pose error of method over all rows given (one grid: every cell and seed)."""
    return {th: median_pose_error([r for r in rows if r["method"] == method and float(r["threshold_px"]) == th])
            for th in thresholds_of([r for r in rows if r["method"] == method])}


def best_threshold(rows, method: str) -> float:
    """The threshold with the lowest median pose error of method over rows (smaller on ties)."""
    scores = {th: s for th, s in threshold_scores(rows, method).items() if not math.isnan(s)}
    if not scores:
        raise ValueError(f"no scored rows of {method!r}")
    return min(scores, key=lambda th: (scores[th], th))


def best_rows(rows, methods) -> list[dict]:
    """Rows of each method at its best threshold over rows (one grid), labelled method @ threshold."""
    out = []
    for m in methods:
        sel = [r for r in rows if r["method"] == m]
        if sel:
            th = best_threshold(sel, m)
            out += [dict(r, method=variant_label(m, th)) for r in sel if float(r["threshold_px"]) == th]
    return out


def choice_table(rows, methods) -> list[str]:
    """Markdown: median pose error over the grid per method and threshold, the chosen one in bold."""
    ths = thresholds_of(rows)
    lines = ["| method | " + " | ".join(f"{th:g} px" for th in ths) + " | best |",
             "|" + "---|" * (len(ths) + 2)]
    for m in methods:
        scores = threshold_scores(rows, m)
        if not scores:
            continue
        best = best_threshold(rows, m)
        cells = [("**%.3g**" if th == best else "%.3g") % scores[th] if th in scores else "–" for th in ths]
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {best:g} px |")
    return lines


def paired_table(rows, a: str, b: str, key, cells) -> list[str]:
    """Markdown: per cell, on how many instances variant a has the lower rotation / pose error than
    variant b (paired by instance; ties and failed pairs left out). Under no difference the count
    is Binomial(n, 1/2): 14-26 of 40 is the two-sided 95% range."""
    lines = [f"| cell | {a}: lower rotation error than {b} in | lower pose error in |", "|---|---|---|"]
    for c in cells:
        sel = {m: {r["instance"]: r for r in rows if r["method"] == m and key(r) == c} for m in (a, b)}
        out = [c]
        for col in ("rot_err_gt_deg", "pose_err_deg"):
            d = [float(sel[a][k][col]) - float(sel[b][k][col]) for k in sel[a] if k in sel[b]]
            d = [x for x in d if math.isfinite(x) and x != 0.0]
            out.append(f"{sum(x < 0 for x in d)}/{len(d)}")
        lines.append("| " + " | ".join(out) + " |")
    return lines
