"""PNG figures in the style of the seed's Fig. 2 (and supp. Fig. 2-3): per setting, one box per
method with the instances overlaid as jittered points; log scales for gaps and errors.
"""
from __future__ import annotations

import math

import numpy as np

GAP_FLOOR = 1e-16  # gaps <= this (including 0 and tiny negatives) are drawn on the floor line
ERR_FLOOR = 1e-8  # degrees
MAX_POINTS = 60  # points overlaid per box (a random subset; the box uses all values)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, dpi):
    """savefig, then a 128-colour palette PNG (about a third of the size) when Pillow is there."""
    plt = _plt()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    try:
        from PIL import Image

        with Image.open(path) as im:
            q = im.convert("RGB").quantize(colors=128)
        q.save(path, optimize=True)
    except Exception:  # Pillow missing or an odd backend: keep matplotlib's file
        pass
    return path


def _colors(methods):
    plt = _plt()
    if len(methods) <= 10:
        cmap, n = plt.get_cmap("tab10"), 10
    else:
        cmap, n = plt.get_cmap("tab20"), 20
    return {m: cmap(i % n) for i, m in enumerate(methods)}


def _finite(vals):
    return [v for v in vals if v is not None and isinstance(v, (int, float)) and math.isfinite(v)]


def _grouped_boxes(ax, groups, methods, values, floor, colors, ylabel, log=True):
    """groups: x labels; values[(g, m)] -> list of floats. One box per (group, method) + points."""
    rng = np.random.default_rng(0)
    M = max(len(methods), 1)
    w = 0.8 / M
    for j, m in enumerate(methods):
        pos, data = [], []
        for gi, g in enumerate(groups):
            v = np.asarray(_finite(values.get((g, m), [])), float)
            if v.size == 0:
                continue
            v = np.maximum(v, floor) if log else v
            x = gi + (j - (M - 1) / 2) * w
            pos.append(x)
            data.append(v)
            pts = v if v.size <= MAX_POINTS else rng.choice(v, MAX_POINTS, replace=False)  # file size
            ax.scatter(x + rng.uniform(-0.3, 0.3, pts.size) * w, pts, s=4, color=colors[m], alpha=0.6,
                       linewidths=0, zorder=4)
        if data:
            bp = ax.boxplot(data, positions=pos, widths=0.75 * w, showfliers=False, patch_artist=True,
                            manage_ticks=False, zorder=3)
            for patch in bp["boxes"]:
                patch.set(facecolor=(*colors[m][:3], 0.25), edgecolor=colors[m])
            for key in ("whiskers", "caps", "medians"):
                for line in bp[key]:
                    line.set(color=colors[m], linewidth=1.0)
    if log:
        ax.set_yscale("log")
        ax.axhline(floor, color="0.6", lw=0.6, ls=":", zorder=1)
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([str(g) for g in groups])
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3, which="major")


def _fmt_value(v):
    v = float(v)
    return str(int(v)) if v.is_integer() else f"{v:g}"


def sweep_figure(rows, param, methods, path, label=None, dpi=72):
    """Fig. 2 style for one swept parameter: gap to f*, rotation error vs f*'s R and vs ground truth."""
    from relpose_ros.bench.sweeps import DEFAULTS, PARAM_LABELS, in_sweep

    plt = _plt()
    rows = [r for r in rows if in_sweep(r, param)]
    groups = sorted({float(r[param]) for r in rows})
    labels = [_fmt_value(g) for g in groups]
    colors = _colors(methods)
    panels = [("gap", GAP_FLOOR, "gap f - f* (cost)"),
              ("rot_err_opt_deg", ERR_FLOOR, "rot. err. vs certified opt. [deg]"),
              ("rot_err_gt_deg", ERR_FLOOR, "rot. err. vs ground truth [deg]")]
    width = min(16.0, max(8.0, 0.2 * len(groups) * max(1, len(methods)) + 3))
    fig, axes = plt.subplots(len(panels), 1, figsize=(width, 8.5), sharex=True)
    for ax, (key, floor, ylabel) in zip(axes, panels):
        values = {}
        for r in rows:
            values.setdefault((_fmt_value(r[param]), r["method"]), []).append(r[key])
        _grouped_boxes(ax, labels, methods, values, floor, colors, ylabel)
    axes[-1].set_xlabel(label or PARAM_LABELS.get(param, param))
    others = ", ".join(f"{k}={_fmt_value(v)}" for k, v in DEFAULTS.items() if k != param)
    n_inst = len({r["instance"] for r in rows})
    axes[0].set_title(f"sweep over {PARAM_LABELS.get(param, param)} ({others}); {n_inst} instances per "
                      f"setting; values <= floor drawn on the dotted line", fontsize=9)
    handles = [plt.Line2D([], [], color=colors[m], marker="s", ls="", label=m) for m in methods]
    fig.legend(handles=handles, loc="upper center", ncol=min(len(methods), 6), fontsize=8,
               bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path, dpi)


def timing_figure(rows, methods, path, dpi=72):
    """Median wall time per solve vs N (the N sweep), 25-75 % band, log-log."""
    from relpose_ros.bench.sweeps import in_sweep

    plt = _plt()
    rows = [r for r in rows if in_sweep(r, "num_points")]
    colors = _colors(methods)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in methods:
        Ns = sorted({int(r["num_points"]) for r in rows if r["method"] == m})
        med, lo, hi = [], [], []
        for n in Ns:
            t = _finite([r["time_ms"] for r in rows if r["method"] == m and int(r["num_points"]) == n])
            med.append(np.median(t))
            lo.append(np.percentile(t, 25))
            hi.append(np.percentile(t, 75))
        if Ns:
            ax.plot(Ns, med, "o-", color=colors[m], label=m, ms=3)
            ax.fill_between(Ns, lo, hi, color=colors[m], alpha=0.15, linewidth=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("N (pairs)")
    ax.set_ylabel("wall time per solve [ms] (median, IQR band)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return _save(fig, path, dpi)


def real_figure(rows, methods, path, dpi=72):
    """Supp. Fig. 2-3 style on bag frames: per bag, gap to f*, rotation and translation error vs GT."""
    plt = _plt()
    groups = sorted({r["bag"] for r in rows})
    colors = _colors(methods)
    panels = [("gap", GAP_FLOOR, "gap f - f* (cost)"),
              ("rot_err_opt_deg", ERR_FLOOR, "rot. err. vs certified opt. [deg]"),
              ("rot_err_gt_deg", 1e-3, "rot. err. vs ground truth [deg]"),
              ("trans_err_gt_deg", 1e-2, "t-direction err. vs GT [deg]")]
    width = min(16.0, max(8.0, 0.2 * len(groups) * max(1, len(methods)) + 3))
    fig, axes = plt.subplots(len(panels), 1, figsize=(width, 10), sharex=True)
    for ax, (key, floor, ylabel) in zip(axes, panels):
        values = {}
        for r in rows:
            values.setdefault((r["bag"], r["method"]), []).append(r[key])
        _grouped_boxes(ax, groups, methods, values, floor, colors, ylabel)
    axes[-1].set_xlabel("bag")
    handles = [plt.Line2D([], [], color=colors[m], marker="s", ls="", label=m) for m in methods]
    fig.legend(handles=handles, loc="upper center", ncol=min(len(methods), 6), fontsize=8,
               bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path, dpi)


def accuracy_figures(rows, grid, methods, out_dir, dpi=72) -> list[str]:
    """accuracy_<grid>.png (every method, at every threshold of a sweep) and, for a threshold sweep,
    accuracy_<grid>_best.png (each method at its best threshold for the grid, bench/thresholds.py)."""
    import os

    from relpose_ros.bench import thresholds as TH

    rows = [r for r in rows if r["grid"] == grid]
    methods = [m for m in methods if any(r["method"] == m for r in rows)]
    paths = [accuracy_figure(TH.labelled(rows), grid, TH.variant_names(methods, rows),
                             os.path.join(out_dir, f"accuracy_{grid}.png"), dpi=dpi,
                             note="same inputs, every method at every threshold" if TH.is_sweep(rows) else
                             "same inputs and threshold for every method")]
    if TH.is_sweep(rows):
        best = TH.best_rows(rows, methods)
        paths.append(accuracy_figure(best, grid, list(dict.fromkeys(r["method"] for r in best)),
                                     os.path.join(out_dir, f"accuracy_{grid}_best.png"), dpi=dpi,
                                     note="each method at its best threshold for the whole grid"))
    return paths


def accuracy_figure(rows, grid, methods, path, dpi=72, note="same inputs and threshold for every method"):
    """One accuracy grid: rotation and t-direction error vs ground truth (boxes per cell and method)
    and the pose AUC@5/10/20 (bars)."""
    from relpose_ros.bench.metrics import AUC_THRESHOLDS, pose_auc
    from relpose_ros.bench.sweeps import cell_label

    plt = _plt()
    rows = [r for r in rows if r["grid"] == grid]
    cells = list(dict.fromkeys(cell_label(r) for r in rows))
    methods = [m for m in methods if any(r["method"] == m for r in rows)]
    colors = _colors(methods)
    width = min(16.0, max(8.0, 0.35 * len(cells) * max(1, len(methods)) + 3))
    fig, axes = plt.subplots(3, 1, figsize=(width, 9.5), sharex=True)
    for ax, (key, floor, ylabel) in zip(axes[:2], [("rot_err_gt_deg", 1e-3, "rot. err. vs GT [deg]"),
                                                    ("trans_err_gt_deg", 1e-2, "t-dir. err. vs GT [deg]")]):
        values = {}
        for r in rows:
            values.setdefault((cell_label(r), r["method"]), []).append(r[key])
        _grouped_boxes(ax, cells, methods, values, floor, colors, ylabel)
    ax = axes[2]
    w = 0.8 / max(len(methods), 1)
    for j, m in enumerate(methods):
        for gi, c in enumerate(cells):
            auc = pose_auc([float(r["pose_err_deg"]) for r in rows if r["method"] == m and cell_label(r) == c])
            x = gi + (j - (len(methods) - 1) / 2) * w
            for k, a in enumerate(auc):  # AUC@5 solid, @10 / @20 lighter on top
                ax.bar(x, 100 * a, w * 0.9, color=(*colors[m][:3], 1.0 - 0.3 * k), zorder=3 - k,
                       edgecolor="none")
    ax.set_ylabel(f"pose AUC@{'/'.join(f'{t:g}' for t in AUC_THRESHOLDS)} [%] (dark = @5)")
    ax.set_ylim(0, 100)
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_xticks(range(len(cells)))
    ax.set_xticklabels(cells, fontsize=8)
    n_inst = len({r["instance"] for r in rows})
    axes[0].set_title(f"accuracy grid '{grid}': {n_inst} instances per cell, {note}", fontsize=9)
    handles = [plt.Line2D([], [], color=colors[m], marker="s", ls="", label=m) for m in methods]
    fig.legend(handles=handles, loc="upper center", ncol=min(len(methods), 6), fontsize=8,
               bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path, dpi)
