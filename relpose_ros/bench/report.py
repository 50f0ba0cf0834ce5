"""CSV of every instance and the Markdown summary (certified %, errors, times per method/setting)."""
from __future__ import annotations

import csv
import math

import numpy as np

from relpose_ros.bench.metrics import FIELDS, pose_error_deg

CERT_TOL = 1e-9  # the seed's tolerance: |gap| below this counts as "at the certified optimum"
SYNTH_FIELDS = ("sigma_px", "num_points", "fov_deg", "max_t", "instance", "seed", "baseline_m") + FIELDS
REAL_FIELDS = ("bag", "frame", "stamp_ns", "frame_id", "num_pairs", "gt_baseline_m") + FIELDS
ACCURACY_FIELDS = ("grid",) + tuple(k for k in ("sigma_px", "num_points", "fov_deg", "min_depth", "max_depth",
                                             "focal_px", "translation", "outlier_ratio")) + (
    "threshold_px", "instance", "seed", "baseline_m") + FIELDS


def write_csv(rows, path, fields):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, "")) for k in fields})
    return path


def read_csv(path) -> list[dict]:
    """Rows written by write_csv, with numbers, booleans and NaN restored (for --from-csv)."""
    text_cols = {"method", "family", "status", "path", "f_star_source", "bag", "frame_id", "grid"}
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if k in text_cols:
                    row[k] = v
                elif v in ("True", "False"):
                    row[k] = v == "True"
                elif v == "":
                    row[k] = ""
                else:
                    try:
                        row[k] = int(v) if k in ("instance", "seed", "num_points", "n_used", "frame",
                                                 "stamp_ns", "num_pairs") else float(v)
                    except ValueError:
                        row[k] = v
            if "pose_err_deg" not in row and "rot_err_gt_deg" in row:  # CSVs from before the AUC column
                rot, tr = row["rot_err_gt_deg"], row["trans_err_gt_deg"]
                failed = not (isinstance(rot, float) and isinstance(tr, float))
                row["pose_err_deg"] = pose_error_deg(float("nan") if failed else rot,
                                                     float("nan") if failed else tr, failed)
            out.append(row)
    return out


def _cell(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return v


def _vals(rows, key):
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return np.asarray(out)


def _pct(v, q):
    return float(np.percentile(v, q)) if v.size else float("nan")


def _g(x, digits=2):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{digits + 1}g}"


def _status_counts(rows) -> str:
    counts: dict = {}
    for r in rows:
        if r["status"] not in ("certified", "uncertified"):
            counts[r["status"]] = counts.get(r["status"], 0) + 1
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


def method_stats(rows) -> dict:
    """Aggregates over a set of rows of one method."""
    n = len(rows)
    gap = _vals(rows, "gap")
    so = [r for r in rows if r.get("self_optimal") != ""]
    return {
        "n": n,
        "certified_pct": 100.0 * sum(bool(r["certified"]) for r in rows) / n if n else float("nan"),
        "self_optimal_pct": (100.0 * sum(r["self_optimal"] is True for r in so) / len(so)) if so else None,
        "at_opt_pct": 100.0 * float(np.mean(np.abs(gap) <= CERT_TOL)) if gap.size else float("nan"),
        "below_opt": int(np.sum(gap < -CERT_TOL)),
        "gap_med": _pct(gap, 50), "gap_max": float(gap.max()) if gap.size else float("nan"),
        "rot_opt_med": _pct(_vals(rows, "rot_err_opt_deg"), 50),
        "rot_opt_p95": _pct(_vals(rows, "rot_err_opt_deg"), 95),
        "rot_gt_med": _pct(_vals(rows, "rot_err_gt_deg"), 50),
        "rot_gt_p95": _pct(_vals(rows, "rot_err_gt_deg"), 95),
        "t_gt_med": _pct(_vals(rows, "trans_err_gt_deg"), 50),
        "time_med": _pct(_vals(rows, "time_ms"), 50),
        "statuses": _status_counts(rows),
        "failures": sum(r["status"] in ("solver_failure", "insufficient_data", "invalid_input") for r in rows),
    }


HEADER = ("| {key} | method | n | cert. % | self-opt. % | at f* % | gap med | gap max | rot vs f* med / p95 [deg] "
          "| rot vs GT med / p95 [deg] | t-dir vs GT med [deg] | time med [ms] |")


def _row(keyval, m, s):
    so = "–" if s["self_optimal_pct"] is None else f"{s['self_optimal_pct']:.0f}"
    fail = f" ({s['statuses']})" if s["statuses"] else ""
    below = f" **{s['below_opt']} below f\\***" if s["below_opt"] else ""
    return (f"| {keyval} | {m}{fail} | {s['n']} | {s['certified_pct']:.0f} | {so} | {s['at_opt_pct']:.0f}{below} | "
            f"{_g(s['gap_med'])} | {_g(s['gap_max'])} | {_g(s['rot_opt_med'])} / {_g(s['rot_opt_p95'])} | "
            f"{_g(s['rot_gt_med'])} / {_g(s['rot_gt_p95'])} | {_g(s['t_gt_med'])} | {_g(s['time_med'])} |")


def _table(rows, methods, key, keyname, values):
    lines = [HEADER.format(key=keyname), "|" + "---|" * 12]
    for v in values:
        for m in methods:
            sel = [r for r in rows if r["method"] == m and key(r) == v]
            if sel:
                lines.append(_row(v, m, method_stats(sel)))
    return lines


LEGEND = """Columns: *cert. %* = certified by a recomputable lower bound (ours only; other statuses such as
`pure_rotation` or `ambiguous` are counted in brackets after the method and are not certified);
*self-opt. %* = a peer's own optimality flag (nonmin-pose's rank test, not a certificate);
*at f\\* %* = |f − f\\*| ≤ 1e-9 where f\\* is the lowest certified cost on the instance (or, when no
method certified, the lowest cost within tolerance of the best valid lower bound: CSV column
`f_star_source`); *gap* = f − f\\* (cost units; the seed's Δ uses d\\*, the CSV has both as `gap` and
`gap_bound`); rotation errors are geodesic angles to the certified optimum's R\\* and to ground truth;
*t-dir* = angle between translation directions (sign included); times are wall time per call on this
machine (2 shared cores). A **k below f\\*** mark would mean a certificate was wrong (a method beat a
certified cost by more than 1e-9); it should never appear."""


ACC_HEADER = ("| {key} | method | n | rot vs GT med [deg] | t-dir vs GT med [deg] | AUC@5 | AUC@10 | AUC@20 "
              "| pure_rotation % | certified % | time med [ms] |")


def accuracy_stats(rows) -> dict:
    from relpose_ros.bench.metrics import pose_auc

    n = len(rows)
    auc = pose_auc([float(r["pose_err_deg"]) for r in rows])
    return {"n": n, "rot_gt_med": _pct(_vals(rows, "rot_err_gt_deg"), 50),
            "t_gt_med": _pct(_vals(rows, "trans_err_gt_deg"), 50), "auc": auc,
            "pure_pct": 100.0 * sum(r["status"] == "pure_rotation" for r in rows) / n if n else float("nan"),
            "certified_pct": 100.0 * sum(bool(r["certified"]) for r in rows) / n if n else float("nan"),
            "time_med": _pct(_vals(rows, "time_ms"), 50)}


def accuracy_table(rows, methods, key, keyname, values) -> list[str]:
    """Medians vs ground truth and pose AUC@5/10/20 per (group, method)."""
    lines = [ACC_HEADER.format(key=keyname), "|" + "---|" * 11]
    for v in values:
        for m in methods:
            sel = [r for r in rows if r["method"] == m and key(r) == v]
            if sel:
                s = accuracy_stats(sel)
                a5, a10, a20 = (f"{100 * a:.1f}" for a in s["auc"])
                lines.append(f"| {v} | {m} | {s['n']} | {_g(s['rot_gt_med'])} | {_g(s['t_gt_med'])} | {a5} | {a10} "
                             f"| {a20} | {s['pure_pct']:.0f} | {s['certified_pct']:.0f} | {_g(s['time_med'])} |")
    return lines


def accuracy_markdown(rows, methods) -> list[str]:
    """One table per accuracy grid (sweeps.ACCURACY_GRIDS), cells in grid order; with several
    thresholds (bench/thresholds.py) every method at every threshold, the threshold choice and
    each method at its best threshold."""
    from relpose_ros.bench import thresholds as TH
    from relpose_ros.bench.sweeps import ACCURACY_BASE, CELL_KEYS, cell_label

    out = []
    for grid in dict.fromkeys(r["grid"] for r in rows):
        sel = [r for r in rows if r["grid"] == grid]
        present = [m for m in methods if any(r["method"] == m for r in sel)]
        fixed = ", ".join(f"{k} = {v:g}" for k, v in ACCURACY_BASE.items() if k not in CELL_KEYS[grid]
                          and not (grid == "narrow_fov" and k == "focal_px"))
        if grid == "narrow_fov":
            fixed += f", focal_px = {float(sel[0]['focal_px']):g}"
        ths = TH.thresholds_of(sel)
        cells = list(dict.fromkeys(cell_label(r) for r in sel))
        out += [f"## Accuracy: {grid} ({fixed}; threshold {' / '.join(f'{t:g}' for t in ths)} px for every method)",
                ""]
        out += accuracy_table(TH.labelled(sel), TH.variant_names(present, sel), cell_label, "cell", cells)
        out.append("")
        if TH.is_sweep(sel):
            out += [f"### {grid}: threshold choice (median pose error [deg] over all cells and seeds of the grid)",
                    ""]
            out += TH.choice_table(sel, present)
            out += ["", f"### {grid}: each method at its best threshold (the same for every cell of the grid)", ""]
            best = TH.best_rows(sel, present)
            variants = list(dict.fromkeys(r["method"] for r in best))
            out += accuracy_table(best, variants, cell_label, "cell", cells)
            out.append("")
            if len(variants) == 2:
                out += [f"### {grid}: paired per instance, best vs best", ""]
                out += TH.paired_table(best, variants[0], variants[1], cell_label, cells)
                out.append("")
    return out


ACC_LEGEND = """Accuracy columns: medians of the rotation and translation-direction errors against ground truth;
AUC@k = area under the recall curve of max(rotation error, t-direction error) up to k degrees, divided by k
(SuperGlue / LoFTR protocol; a failed estimate counts as a miss), in percent."""


def summary_markdown(synth_rows, methods, sweeps=None, real_rows=None, command="", notes=(),
                     accuracy_rows=None) -> str:
    from relpose_ros.bench.plots import _fmt_value
    from relpose_ros.bench.sweeps import DEFAULTS, PARAM_LABELS, in_sweep

    out = ["# relpose_bench summary", ""]
    if command:
        out += ["Command:", "", "```", command, "```", ""]
    for n in notes:
        out.append(f"- {n}")
    if notes:
        out.append("")
    out += [LEGEND, ""]
    if synth_rows:
        present = [m for m in methods if any(r["method"] == m for r in synth_rows)]
        out += ["## Synthetic, all settings pooled", ""]
        out += _table(synth_rows, present, lambda r: "all", "settings", ["all"])
        out.append("")
        for param in (sweeps or {}):
            rows = [r for r in synth_rows if in_sweep(r, param)]
            if not rows:
                continue
            vals = sorted({float(r[param]) for r in rows})
            others = ", ".join(f"{k} = {_fmt_value(v)}" for k, v in DEFAULTS.items() if k != param)
            out += [f"## Sweep: {PARAM_LABELS.get(param, param)} ({others})", ""]
            out += _table(rows, present, lambda r, p=param: _fmt_value(r[p]), param,
                          [_fmt_value(v) for v in vals])
            out.append("")
    if real_rows:
        present = [m for m in methods if any(r["method"] == m for r in real_rows)]
        out += ["## Real data (bags)", ""]
        bags = sorted({r["bag"] for r in real_rows})
        out += _table(real_rows, present, lambda r: r["bag"], "bag", bags)
        out += ["", "Real data, accuracy against ground truth:", ""]
        out += accuracy_table(real_rows, present, lambda r: r["bag"], "bag", bags)
        out.append("")
    if accuracy_rows:
        out += [ACC_LEGEND, ""]
        out += accuracy_markdown(accuracy_rows, methods)
    return "\n".join(out) + "\n"
