"""Where the pure-rotation test's threshold sits: its statistic on true pure rotations and on small baselines.

    .venv/bin/python experiments/pure_rotation_calibration.py [--instances 100] [--allowance 0]

The test (degeneracy/pure_rotation.py) flags when F <= q (1 + c / sqrt(m)), q the 99% quantile of
F(2m - 3, m - 5) and c the overfit allowance (OVERFIT_ALLOWANCE unless --allowance is given). For
every published result the run records F / q' of the decisive test (info["parallax_F"] /
info["parallax_F_threshold"], q' = q (1 + c / sqrt(m)) of this run): with --allowance 0 it is F / q, and
one run shows the flag rate any allowance would give (flagged when F / q <= 1 + c / sqrt(m), m ~ N; the
rotation-only competitor's decision depends on the label, so those rates are approximate). The labels
column is the pipeline's own at this run's c.

Null (|t| = 0.5 mm at 3.5-4.5 m): N 30 / 100 / 300 x FOV 20 (f 1500 px) / 60 / 100 (f 800 px), 1 px
noise; without robust on clean data, and robust="ransac" with 30% outliers at a 1 px threshold.
method="fast" throughout (the default "auto" gives the same labels: the parallax test runs on the same
certified optimum; it used to add an SDP solve, ~1 s, to every pure rotation). Alternative: the accuracy grid's
small baselines (T 1.5 / 5 cm at 1-4 m, N 100, FOV 60, 1 px noise),
0% / 30% outliers, robust="ransac" at 1 / 2 / 3 px. Prints quantiles of F / q and flag rates.
"""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.degeneracy import pure_rotation
from relpose_ros.progress import progress

PURE = dict(translation=0.0005, min_depth=3.5, max_depth=4.5, sigma_px=1.0)
SMALL = dict(min_depth=1.0, max_depth=4.0, fov_deg=60.0, num_points=100, sigma_px=1.0)
FOCAL = {20.0: 1500.0, 60.0: 800.0, 100.0: 800.0}


def settings():
    """(name, instance keywords, solve keywords, is a pure rotation)."""
    for n in (30, 100, 300):
        for fov in (20.0, 60.0, 100.0):
            inst = dict(PURE, num_points=n, fov_deg=fov, focal_px=FOCAL[fov])
            yield f"pure N{n} FOV{fov:.0f}", inst, {}, True
            yield (f"pure N{n} FOV{fov:.0f} 30% ransac 1px", dict(inst, outlier_ratio=0.3),
                   dict(robust="ransac", focal_px=FOCAL[fov], threshold_px=1.0), True)
    for T in (0.015, 0.05):
        for out in (0.0, 0.3):
            for th in (1.0, 2.0, 3.0):
                yield (f"T {100 * T:g} cm {out:.0%} ransac {th:g}px", dict(SMALL, translation=T, outlier_ratio=out),
                       dict(robust="ransac", focal_px=800.0, threshold_px=th), False)


def run_setting(inst_kw: dict, solve_kw: dict, k: int):
    """(F / threshold per instance, NaN when no parallax test ran; statuses)."""
    ratios, statuses = [], []
    for s in range(k):
        i = make_instance(s, **inst_kw)
        r = solve_relative_pose(i.f1, i.f2, method="fast", **solve_kw)
        F, q = r.info.get("parallax_F", np.nan), r.info.get("parallax_F_threshold", np.nan)
        ratios.append(F / q if q and np.isfinite(q) else np.nan)
        statuses.append(r.status)
    return np.array(ratios), statuses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--allowance", type=float, default=None, help="overfit allowance c for this run")
    a = ap.parse_args(argv)
    if a.allowance is not None:
        pure_rotation.OVERFIT_ALLOWANCE = a.allowance
    cs = (0.0, 0.75, 1.5)
    print(f"allowance in this run: {pure_rotation.OVERFIT_ALLOWANCE}; flag rate at c = "
          + " / ".join(f"{c:g}" for c in cs) + " is the share with F/q <= 1 + c/sqrt(N) (test run on the result's set)")
    print("| setting | F/q 5 / 50 / 95 / 99% | flagged at c " + " / ".join(f"{c:g}" for c in cs)
          + " | labels (this run) |")
    print("|---|---|---|---|")
    for name, inst_kw, solve_kw, _ in progress(list(settings()), label="settings"):
        ratios, statuses = run_setting(inst_kw, solve_kw, a.instances)
        finite = ratios[np.isfinite(ratios)]
        qs = " / ".join(f"{x:.2f}" for x in np.percentile(finite, [5, 50, 95, 99])) if finite.size else "-"
        n = inst_kw["num_points"]
        rates = " / ".join(f"{100 * np.mean(np.nan_to_num(ratios, nan=np.inf) <= 1 + c / np.sqrt(n)):.0f}%"
                           for c in cs)
        labels = ", ".join(f"{u} {statuses.count(u)}" for u in sorted(set(statuses)))
        print(f"| {name} | {qs} | {rates} | {labels} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
