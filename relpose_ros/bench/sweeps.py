"""Synthetic sweeps of the seed's §6.1: vary one parameter at a time from the reference setting.

Instance k of every setting uses generator seed ``base_seed + k`` (common random numbers: settings
that differ in one parameter share the draw order, which makes paired comparisons less noisy).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relpose_ros.bench.methods import Method
from relpose_ros.bench.metrics import instance_rows
from relpose_ros.data.synthetic import make_instance
from relpose_ros.progress import Progress

DEFAULTS = {"sigma_px": 0.5, "num_points": 10, "fov_deg": 100.0, "max_t": 2.0}  # seed §6.1
PARAM_LABELS = {"sigma_px": "noise sigma [px]", "num_points": "N (pairs)", "fov_deg": "FOV [deg]",
                "max_t": "max |t| [m]"}
SWEEPS = {  # seed Fig. 2 (sigma 1000 px: the seed's "virtually unbounded noise")
    "sigma_px": [0.0, 0.25, 0.5, 1.0, 2.0, 5.0, 1000.0],
    "num_points": [8, 10, 20, 50, 100, 1000],
    "fov_deg": [40.0, 60.0, 80.0, 100.0, 120.0],
    "max_t": [0.05, 0.25, 0.5, 1.0, 2.0, 4.0],
}
QUICK_SWEEPS = {
    "sigma_px": [0.0, 0.5, 5.0],
    "num_points": [8, 10, 30],
    "fov_deg": [40.0, 100.0],
    "max_t": [0.25, 2.0],
}
ALIASES = {"sigma": "sigma_px", "noise": "sigma_px", "n": "num_points", "N": "num_points",
           "fov": "fov_deg", "t": "max_t", "parallax": "max_t"}
SETTING_KEYS = tuple(DEFAULTS)


@dataclass(frozen=True)
class Setting:
    sigma_px: float
    num_points: int
    fov_deg: float
    max_t: float

    def as_dict(self) -> dict:
        return {"sigma_px": self.sigma_px, "num_points": self.num_points, "fov_deg": self.fov_deg,
                "max_t": self.max_t}


def resolve_sweep_names(names) -> list[str]:
    if not names:
        return list(SWEEPS)
    out = []
    for item in names:
        for n in item.split(","):
            n = n.strip()
            if n:
                key = ALIASES.get(n, n)
                if key not in SWEEPS:
                    raise ValueError(f"unknown sweep {n!r}; known: {list(SWEEPS)} or {list(ALIASES)}")
                out.append(key)
    return out


def settings_for(sweeps: dict[str, list]) -> list[Setting]:
    """Unique settings over all sweeps (the reference setting appears in each sweep, run once)."""
    seen: dict[Setting, None] = {}
    for param, values in sweeps.items():
        for v in values:
            d = dict(DEFAULTS)
            d[param] = v
            seen.setdefault(Setting(float(d["sigma_px"]), int(d["num_points"]), float(d["fov_deg"]),
                                    float(d["max_t"])), None)
    return list(seen)


def in_sweep(row: dict, param: str) -> bool:
    """True if row's setting lies on the sweep of param (all other parameters at the defaults)."""
    return all(float(row[k]) == float(DEFAULTS[k]) for k in SETTING_KEYS if k != param)


def run_setting_instance(methods: list[Method], setting: Setting, k: int, base_seed: int = 0) -> list[dict]:
    seed = base_seed + k
    inst = make_instance(seed, setting.num_points, setting.sigma_px, setting.fov_deg, setting.max_t)
    ctx = {"sigma_px": setting.sigma_px}
    outputs = {m.name: (m.family, m.run(inst.f1, inst.f2, None, ctx)) for m in methods}
    rows = instance_rows(inst.f1, inst.f2, outputs, inst.R, inst.t)
    for r in rows:
        r.update(setting.as_dict())
        r.update({"instance": k, "seed": seed, "baseline_m": inst.baseline})
    return rows


def warm_up(methods: list[Method]) -> None:
    """One untimed call per method (imports, caches, first-call overheads stay out of the timings)."""
    inst = make_instance(10**6, 10, 0.5)
    for m in methods:
        try:
            m.run(inst.f1, inst.f2, None, {"sigma_px": 0.5})
        except Exception:  # the timed run reports failures per instance
            pass


def run_synthetic(methods: list[Method], sweeps: dict[str, list], instances: int, base_seed: int = 0,
                  progress: bool = True) -> list[dict]:
    settings = settings_for(sweeps)
    warm_up(methods)
    bar = Progress(len(settings) * instances, "synthetic", unit="instances", enabled=progress)
    rows: list[dict] = []
    for s in settings:
        for k in range(instances):
            rows.extend(run_setting_instance(methods, s, k, base_seed))
            bar.update(1, f"sigma={s.sigma_px:g} N={s.num_points} fov={s.fov_deg:g} t<={s.max_t:g}")
    return rows


# ------------------------------------------------------------------------------ real data (bags)
def run_bags(methods: list[Method], paths, progress: bool = True, max_frames: int | None = None,
             context: dict | None = None) -> list[dict]:
    """Same metrics on every frame of bags recorded by relpose_record_tum (relpose_ros.data.bags);
    context (focal_px, threshold_px) is passed to every method; without a focal_px in it, the focal
    length the bag stores with each frame (if any)."""
    import os

    import numpy as np

    from relpose_ros.data import bags as bag_io  # written alongside; ImportError is reported by the CLI

    frames = []
    for p in paths:
        fr = list(bag_io.read_matches_bag(p))
        frames += [(os.path.basename(os.path.normpath(str(p))), i, f) for i, f in enumerate(fr[:max_frames])]
    warm_up(methods)
    bar = Progress(len(frames), "bags", unit="frames", enabled=progress)
    rows = []
    for bag, i, frame in frames:
        stamp, frame_id, f1, f2, w, R_gt, t_gt = (frame.stamp_ns, frame.frame_id, frame.f1, frame.f2,
                                                  frame.weights, frame.R, frame.t)
        f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
        w = None if w is None else np.asarray(w, float)
        R_gt = None if R_gt is None else np.asarray(R_gt, float)
        t_gt = None if t_gt is None else np.asarray(t_gt, float).reshape(3)
        ctx = dict(context or {})
        if not ctx.get("focal_px") and frame.focal_px:
            ctx["focal_px"] = frame.focal_px
        outputs = {m.name: (m.family, m.run(f1, f2, w, ctx)) for m in methods}
        for r in instance_rows(f1, f2, outputs, R_gt, t_gt, w):
            r.update({"bag": bag, "frame": i, "stamp_ns": int(stamp), "frame_id": frame_id,
                      "num_pairs": len(f1),
                      "gt_baseline_m": float(np.linalg.norm(t_gt)) if t_gt is not None else float("nan")})
            rows.append(r)
        bar.update(1, f"{bag} frame {i}")
    return rows


# ------------------------------------------------------------------------------ accuracy grids
ACCURACY_BASE = {"sigma_px": 1.0, "num_points": 100, "fov_deg": 60.0, "min_depth": 1.0, "max_depth": 4.0,
                 "focal_px": 800.0, "translation": 0.2, "outlier_ratio": 0.0}
ACCURACY_GRIDS = {  # against ground truth: small baselines, and narrow fields of view at a long focal
    "baseline": [{"translation": T, "outlier_ratio": o} for o in (0.0, 0.3) for T in (0.015, 0.05, 0.2, 1.0)],
    "narrow_fov": [{"fov_deg": F, "focal_px": 1500.0, "outlier_ratio": o}
                   for o in (0.0, 0.3) for F in (20.0, 30.0, 40.0)],
}
ACCURACY_KEYS = tuple(ACCURACY_BASE)
CELL_KEYS = {"baseline": ("translation", "outlier_ratio"), "narrow_fov": ("fov_deg", "outlier_ratio")}


def accuracy_cells(names) -> list[tuple[str, dict]]:
    """(grid, full setting) for every cell of the named grids (all when names is empty)."""
    names = list(ACCURACY_GRIDS) if not names else [n for item in names for n in item.split(",") if n]
    unknown = [n for n in names if n not in ACCURACY_GRIDS]
    if unknown:
        raise ValueError(f"unknown accuracy grid(s) {unknown}; known: {list(ACCURACY_GRIDS)}")
    return [(g, dict(ACCURACY_BASE, **cell)) for g in names for cell in ACCURACY_GRIDS[g]]


def cell_label(row: dict) -> str:
    """'T=0.05 m, 30% out' / 'FOV=20, 0% out' for a row of run_accuracy."""
    if row["grid"] == "baseline":
        head = f"T={float(row['translation']):g} m"
    else:
        head = f"FOV={float(row['fov_deg']):g}"
    return f"{head}, {100 * float(row['outlier_ratio']):.0f}% out"


def run_accuracy(methods: list[Method], cells, instances: int, base_seed: int = 0, threshold_px=1.0,
                 progress: bool = True) -> list[dict]:
    """Ground-truth metrics (pose_err_deg for the AUC) on every cell; instance k uses seed base+k in
    every cell, every method gets the same focal_px and threshold_px in its context. threshold_px: one
    value or several (a threshold sweep: every method runs at each, rows tagged with threshold_px)."""
    ths = [float(threshold_px)] if np.isscalar(threshold_px) else [float(x) for x in threshold_px]
    warm_up(methods)
    bar = Progress(len(cells) * instances * len(ths), "accuracy", unit="runs", enabled=progress)
    rows = []
    for grid, cfg in cells:
        gen = {k: v for k, v in cfg.items() if k != "focal_px"}
        for k in range(instances):
            inst = make_instance(base_seed + k, focal_px=cfg["focal_px"], **gen)
            for th in ths:
                ctx = {"focal_px": cfg["focal_px"], "threshold_px": th}
                outputs = {m.name: (m.family, m.run(inst.f1, inst.f2, None, ctx)) for m in methods}
                for r in instance_rows(inst.f1, inst.f2, outputs, inst.R, inst.t):
                    r.update(cfg)
                    r.update({"grid": grid, "instance": k, "seed": base_seed + k, "baseline_m": inst.baseline,
                              "threshold_px": th})
                    rows.append(r)
                bar.update(1, f"{grid} {cell_label(dict(cfg, grid=grid))} @ {th:g} px")
    return rows
