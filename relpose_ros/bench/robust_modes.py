"""Figures of the robust modes and the pure-rotation label, seeded; prints one line per figure.

    relpose_bench robust                 # full: 200 instances per figure
    relpose_bench robust --instances 20  # quick

Figures: (1) 30% outliers, sigma 0.5 px, N 200: median rotation error, certified fraction, inlier
mask precision/recall; OpenCV findEssentialMat + recoverPose on the same data for reference.
(2) the same at 60% outliers. (3) pure rotation (|t| = 0.5 mm, depths 3.5-4.5 m, N 200), without
and with 30% outliers (ransac): flagged fraction, rotation error, number certified (must be 0).
(4) time of robust "ransac" at N 500, 30% outliers, and of cv2.findEssentialMat, same run.
(5) GNC-TLS at 5/10/30/50% outliers (small sample), and the textbook all-pairs start at 30%.
"""
from __future__ import annotations

import argparse
import time
import warnings
from functools import partial

import numpy as np

from relpose_ros.core import METHODS, solve_relative_pose
from relpose_ros.data.synthetic import FOCAL_PX, make_instance
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.problem import validate_bearings
from relpose_ros.progress import progress
from relpose_ros.robust.gnc import run_gnc
from relpose_ros.robust.options import RobustOptions

PURE = dict(translation=0.0005, min_depth=3.5, max_depth=4.5)
THRESHOLD_RAD = RobustOptions.threshold  # also OpenCV's threshold here (normalized coordinates)


def opencv_pose(inst, threshold=THRESHOLD_RAD):
    """cv2.findEssentialMat (RANSAC) + recoverPose on normalized image points; (R, seconds)."""
    import cv2

    p1 = inst.f1[:, :2] / inst.f1[:, 2:]
    p2 = inst.f2[:, :2] / inst.f2[:, 2:]
    t0 = time.perf_counter()
    E, mask = cv2.findEssentialMat(p2, p1, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=threshold)
    dt = time.perf_counter() - t0
    if E is None:
        return None, dt
    _, R, _, _ = cv2.recoverPose(E[:3], p2, p1, np.eye(3), mask=mask)
    return R, dt  # cv2's R maps camera-2 points into camera 1 (x1 = R x2 + t): our convention


def mask_quality(res, inst):
    m = res.inliers
    tp = np.sum(m & ~inst.outliers)
    return tp / max(1, m.sum()), tp / max(1, np.sum(~inst.outliers))


def outlier_figure(k, ratio, method, seed0):
    errs, cert, prec, rec, cv_errs = [], [], [], [], []
    for s in progress(range(seed0, seed0 + k), label=f"{int(ratio * 100)}% outliers"):
        inst = make_instance(s, 200, sigma_px=0.5, outlier_ratio=ratio)
        res = solve_relative_pose(inst.f1, inst.f2, method=method, robust="ransac")
        errs.append(rotation_angle_deg(res.R, inst.R))
        cert.append(res.certified)
        p, r = mask_quality(res, inst)
        prec.append(p)
        rec.append(r)
        Rc, _ = opencv_pose(inst)
        cv_errs.append(np.inf if Rc is None else rotation_angle_deg(Rc, inst.R))
    print(f"[{int(ratio * 100)}% outliers, sigma 0.5 px, N 200, {k} instances, method {method}] "
          f"median rot err {np.median(errs):.4f} deg (p90 {np.percentile(errs, 90):.4f}, max {np.max(errs):.3f}); "
          f"certified {np.mean(cert) * 100:.1f}%; inlier precision {np.mean(prec):.4f} recall {np.mean(rec):.4f}; "
          f"OpenCV findEssentialMat+recoverPose median {np.median(cv_errs):.4f} deg")


def pure_rotation_figure(k, method, seed0, ratio, robust):
    flagged, errs, cert_t = [], [], 0
    for s in progress(range(seed0, seed0 + k), label="pure rotation"):
        inst = make_instance(s, 200, sigma_px=0.5, outlier_ratio=ratio, **PURE)
        res = solve_relative_pose(inst.f1, inst.f2, method=method, robust=robust)
        flagged.append(res.status == "pure_rotation")
        errs.append(rotation_angle_deg(res.R, inst.R))
        cert_t += int(res.certified)
    print(f"[pure rotation |t| 0.5 mm at 3.5-4.5 m, N 200, {int(ratio * 100)}% outliers, robust {robust}, "
          f"{k} instances, method {method}] flagged pure_rotation {np.mean(flagged) * 100:.1f}%; "
          f"median rot err {np.median(errs):.4f} deg (max {np.max(errs):.4f}); certified with a translation: {cert_t}")


def timing_figure(k, method, seed0):
    ours, cv = [], []
    for s in progress(range(seed0, seed0 + k), label="timing"):
        inst = make_instance(s, 500, sigma_px=0.5, outlier_ratio=0.3)
        t0 = time.perf_counter()
        solve_relative_pose(inst.f1, inst.f2, method=method, robust="ransac")
        ours.append(time.perf_counter() - t0)
        cv.append(opencv_pose(inst)[1])
    mo, mc = np.median(ours), np.median(cv)
    print(f"[timing N 500, 30% outliers, {k} instances, method {method}] robust ransac median {mo * 1e3:.1f} ms; "
          f"cv2.findEssentialMat median {mc * 1e3:.2f} ms; ratio {mo / mc:.1f}x")


def gnc_figure(k, method, seed0):
    """GNC-TLS (default start: better of all-pairs and a 5-point consensus; see relpose_ros/robust/gnc.py),
    plus the textbook all-pairs start at 30% for reference."""
    def solve(a, b, weights=None):
        return solve_relative_pose(a, b, method=method, weights=weights)

    for ratio, variant in ((0.05, None), (0.1, None), (0.3, None), (0.5, None), (0.3, "textbook")):
        errs, cert, inner, times, solves = [], [], [], [], []
        for s in progress(range(seed0, seed0 + k), label=f"gnc {int(ratio * 100)}%"):
            inst = make_instance(s, 200, sigma_px=0.5, outlier_ratio=ratio)
            t0 = time.perf_counter()
            if variant is None:
                res = solve_relative_pose(inst.f1, inst.f2, method=method, robust="gnc")
            else:
                run = partial(run_gnc, start="allpairs", mu0_quantile=1.0)
                res = run(validate_bearings(inst.f1, inst.f2, None), solve)
            times.append(time.perf_counter() - t0)
            errs.append(rotation_angle_deg(res.R, inst.R))
            cert.append(res.certified)
            solves.append(res.info["gnc_inner_solves"])
            inner.append(res.info["gnc_inner_certified"] / res.info["gnc_inner_solves"])
        name = "gnc" if variant is None else "gnc textbook all-pairs start"
        print(f"[{name} {int(ratio * 100)}% outliers, N 200, {k} instances, method {method}] median rot err "
              f"{np.median(errs):.4f} deg (max {np.max(errs):.3f}); "
              f"within 0.5 deg {np.mean(np.array(errs) < 0.5) * 100:.0f}%; "
              f"final certified {np.mean(cert) * 100:.0f}%; inner solves certified {np.mean(inner) * 100:.0f}%; "
              f"inner solves median {np.median(solves):.0f}; time median {np.median(times) * 1e3:.1f} ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench robust", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=200, help="instances per figure (default 200)")
    ap.add_argument("--timing-instances", type=int, default=None, help="default: min(instances, 50); 0 skips")
    ap.add_argument("--gnc-instances", type=int, default=None, help="default: min(instances, 20); 0 skips")
    ap.add_argument("--method", default="fast" if "fast" in METHODS else "sdp")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)
    k = a.instances
    print(f"# relpose_bench robust: method {a.method}, focal {FOCAL_PX:.0f} px, threshold {THRESHOLD_RAD} rad")
    if k > 0:  # --instances 0: only the timing / gnc figures
        outlier_figure(k, 0.3, a.method, 0)
        outlier_figure(k, 0.6, a.method, 10_000)
        pure_rotation_figure(k, a.method, 20_000, 0.0, None)
        pure_rotation_figure(k, a.method, 30_000, 0.3, "ransac")
    kt = min(k, 50) if a.timing_instances is None else a.timing_instances
    kg = min(k, 20) if a.gnc_instances is None else a.gnc_instances
    if kt > 0:
        timing_figure(kt, a.method, 40_000)
    if kg > 0:
        gnc_figure(kg, a.method, 50_000)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
