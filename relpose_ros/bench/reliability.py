"""Honesty of the labels on adversarial inputs: planar scenes, random bearings, heavy outliers.

    relpose_bench reliability [--seeds 40] [--random-trials 20]

Prints, per setting, the counts by status and how many results a SLAM stack would fuse (status
certified, diagnostics level OK) while wrong: planar scenes (N 100, sigma 0.5 px; OK with > 1 deg
rotation error must be 0, >= 90% ambiguous), random bearings (N 100 / 500 / 2000: no_consensus),
80 / 85 / 90% outliers at N 200 (certified with > 5 deg must be 0). All with robust="ransac".
Then the same count with the threshold at the noise level (1 px noise, f 800 px, threshold_px 1, N 100,
FOV 60 deg, depth 1-4 m; 0 and 30% outliers): planar, a thin slab (depth 3.9-4.1 m), pure rotation,
generic motion (T 0.2 m), narrow FOV (20 deg, f 1500 px), a small baseline (T 1.5 cm); "wrong" there
is > 1 deg, and "beyond 3 sigma" counts the fused results whose published covariance excludes the truth
(rotation or translation direction outside its 99.73% region), the failure a small baseline has.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np
import scipy.stats

from relpose_ros.bench.coverage import mahalanobis
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance, random_unit
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.progress import progress


NOISE_LEVEL = {  # make_instance keywords of the noise-level-threshold settings
    "planar": dict(translation=0.2, planar=True),
    "slab (depth 3.9-4.1 m)": dict(translation=0.2, min_depth=3.9, max_depth=4.1),
    "pure rotation": dict(translation=0.0),
    "generic T 0.2 m": dict(translation=0.2),
    "narrow FOV 20 deg, T 0.2 m": dict(translation=0.2, fov_deg=20, focal_px=1500.0),
    "small baseline T 1.5 cm": dict(translation=0.015),
}
_ROT3, _DIR3 = (float(scipy.stats.chi2.ppf(0.9973, k)) for k in (3, 2))


def _run(cases, label: str, wrong_deg: float, **solve_kw):
    """cases: (f1, f2, R_true or None, t_true or None); returns (status counts, fused-while-wrong count,
    fused with the truth beyond the published 3 sigma)."""
    counts, wrong, beyond = collections.Counter(), 0, 0
    for f1, f2, R, t in progress(cases, label=label):
        res = solve_relative_pose(f1, f2, robust="ransac", **solve_kw)
        counts[res.status] += 1
        fused = res.status == "certified"
        wrong += fused and (R is None or rotation_angle_deg(res.R, R) > wrong_deg)
        if fused and t is not None and res.covariance is not None:
            m_rot, m_dir = mahalanobis(res.covariance, res.R, res.t, R, t)
            beyond += m_rot > _ROT3 or m_dir > _DIR3
    return counts, wrong, beyond


def _line(label, counts, wrong, wrong_deg, total):
    parts = " ".join(f"{k}={v}" for k, v in sorted(counts.items()))
    return f"{label:<34} {parts:<60} fused while wrong (> {wrong_deg:g} deg or no truth): {wrong}/{total}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="relpose_bench reliability", description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=40, help="seeded instances per synthetic setting")
    p.add_argument("--random-trials", type=int, default=20, help="random-bearing inputs per size")
    a = p.parse_args(argv)
    if a.seeds < 1 or a.random_trials < 1:
        raise ValueError("--seeds and --random-trials must be >= 1")
    planar = [make_instance(s, 100, 0.5, planar=True) for s in range(a.seeds)]
    counts, wrong, _ = _run([(i.f1, i.f2, i.R, None) for i in planar], "planar", 1.0)
    print(_line("planar N 100 sigma 0.5 px", counts, wrong, 1.0, a.seeds)
          + f"; ambiguous {100 * counts['ambiguous'] / a.seeds:.0f}%")
    rng = np.random.default_rng(0)
    for n in (100, 500, 2000):
        cases = [(random_unit(rng, n), random_unit(rng, n), None, None) for _ in range(a.random_trials)]
        counts, wrong, _ = _run(cases, f"random N {n}", 5.0)
        print(_line(f"random bearings N {n}", counts, wrong, 5.0, a.random_trials))
    for frac in (0.8, 0.85, 0.9):
        insts = [make_instance(s, 200, 0.5, outlier_ratio=frac) for s in range(a.seeds)]
        counts, wrong, _ = _run([(i.f1, i.f2, i.R, None) for i in insts], f"outliers {frac:.0%}", 5.0)
        print(_line(f"{frac:.0%} outliers N 200", counts, wrong, 5.0, a.seeds))
    for name, kw in NOISE_LEVEL.items():
        kw = dict(dict(fov_deg=60, min_depth=1, max_depth=4, focal_px=800.0), **kw)
        for frac in (0.0, 0.3):
            insts = [make_instance(s, 100, 1.0, outlier_ratio=frac, **kw) for s in range(a.seeds)]
            counts, wrong, beyond = _run([(i.f1, i.f2, i.R, i.t) for i in insts], name, 1.0, focal_px=kw["focal_px"])
            print(_line(f"{name}, {frac:.0%} out (1 px)", counts, wrong, 1.0, a.seeds)
                  + f"; fused beyond 3 sigma: {beyond}/{a.seeds}")
    return 0
