"""Per-instance metrics (seed §6): gap w.r.t. the certified optimum, rotation / translation errors.

On one instance with outputs {method: MethodOutput}:
- cost f(R, t) = sum_i w_i (t . (f1_i x R f2_i))^2, recomputed here for every method from its (R, t)
  (the same objective for all methods, seed §6: "fair to compare ... the attained objective value");
  for ours from the certified algebraic optimum (R_certified, t_certified), not the refined pose.
- f* = the lowest cost among certified outputs on all pairs (NaN if none; robust variants, certified
  on their inlier subset, do not count); (R*, t*) its pose. If no output is certified (e.g. core
  reports pure_rotation / ambiguous although its bound is tight) but some cost is within core's
  tolerance of d*, f* is the lowest such cost (f_star_source = "bound"): that cost is provably
  optimal by the same argument.
- gap = f - f*  (<= tolerance for certified methods; a baseline below -tolerance would mean a
  certificate was wrong).
- d* = the highest valid lower bound any output carries (certified or not: a bound is a bound);
  gap_bound = f - d* is the seed's Delta = f_hat - d*.
- rot_err_opt / trans_err_opt: angle to (R*, t*); rot_err_gt / trans_err_gt: angle to ground truth
  (translation direction only, with sign; NaN when ground truth has no translation).
- pose_err_deg = max(rot_err_gt, trans_err_gt) (inf when the method returned no pose), and
  pose_auc(): its AUC at 5/10/20 deg (SuperGlue / LoFTR protocol: area under the recall curve up to
  the threshold, divided by it).
"""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.bench.methods import MethodOutput

BOUND_ABS_TOL = 1e-9  # core's defaults (the seed's 1e-9; relative 1e-6)
BOUND_REL_TOL = 1e-6
FIELDS = ("method", "family", "status", "path", "certified", "self_optimal", "cost", "lower_bound",
          "f_star", "f_star_source", "d_star", "gap", "gap_bound", "rot_err_opt_deg", "trans_err_opt_deg",
          "rot_err_gt_deg", "trans_err_gt_deg", "pose_err_deg", "time_ms", "n_used")
AUC_THRESHOLDS = (5.0, 10.0, 20.0)

NAN = float("nan")


def epipolar_cost(f1, f2, R, t, weights=None) -> float:
    """sum_i w_i (t . (f1_i x R f2_i))^2 on unit-normalized bearings."""
    f1 = np.asarray(f1, float)
    f2 = np.asarray(f2, float)
    f1 = f1 / np.linalg.norm(f1, axis=1, keepdims=True)
    f2 = f2 / np.linalg.norm(f2, axis=1, keepdims=True)
    r = np.cross(f1, f2 @ np.asarray(R).T) @ (np.asarray(t) / np.linalg.norm(t))
    w = np.ones(len(r)) if weights is None else np.asarray(weights, float).reshape(-1)
    return float(w @ r**2)


def rotation_error_deg(Ra, Rb) -> float:
    """Geodesic angle, accurate near 0: |Ra - Rb|_F = 2 sqrt(2) sin(theta / 2).

    geometry.rotation_angle_deg uses arccos of the trace, which bottoms out near 1e-6 deg for
    identical rotations; gaps of 1e-12 need errors resolved well below that. Same value otherwise.
    """
    d = np.linalg.norm(np.asarray(Ra) - np.asarray(Rb)) / (2.0 * np.sqrt(2.0))
    if d < 0.5:  # theta < 60 deg: the chordal formula is well conditioned
        return float(np.degrees(2.0 * np.arcsin(d)))
    return rotation_angle_deg(Ra, Rb)


def direction_error_deg(a, b) -> float:
    """Angle between directions (sign matters), accurate near 0: |a - b| = 2 sin(theta / 2)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    d = np.linalg.norm(a - b) / 2.0
    if d < 0.5:
        return float(np.degrees(2.0 * np.arcsin(d)))
    return direction_angle_deg(a, b)


def _angle_R(a, b):
    return NAN if a is None or b is None else rotation_error_deg(a, b)


def _angle_t(a, b):
    if a is None or b is None or np.linalg.norm(a) == 0 or np.linalg.norm(b) == 0:
        return NAN
    return direction_error_deg(a, b)


def pose_error_deg(rot_err: float, trans_err: float, failed: bool) -> float:
    """max(rotation, t-direction) error; inf for a failed method, NaN without ground truth."""
    if failed:
        return float("inf")
    return max(rot_err, trans_err) if math.isfinite(rot_err) and math.isfinite(trans_err) else NAN


def pose_auc(errors, thresholds=AUC_THRESHOLDS) -> list[float]:
    """AUC of the recall-vs-error curve up to each threshold / threshold (SuperGlue's pose AUC).
    NaN errors (no ground truth) are left out; inf (failures) count as misses."""
    e = np.sort(np.asarray([x for x in errors if not math.isnan(x)], float))
    if e.size == 0:
        return [NAN for _ in thresholds]
    recall = np.arange(1, e.size + 1) / e.size
    e, recall = np.r_[0.0, e], np.r_[0.0, recall]
    out = []
    for th in thresholds:
        last = int(np.searchsorted(e, th))
        x = np.r_[e[:last], th]
        y = np.r_[recall[:last], recall[last - 1]]
        out.append(float(np.sum(np.diff(x) * (y[:-1] + y[1:]) / 2.0) / th))
    return out


def instance_rows(f1, f2, outputs: dict[str, tuple[str, MethodOutput]], R_gt=None, t_gt=None,
                  weights=None) -> list[dict]:
    """One row per method. outputs: name -> (family, MethodOutput)."""
    costs, alg = {}, {}
    for name, (_, out) in outputs.items():
        alg[name] = out.info.get("pose_certified", (out.R, out.t))  # ours: the algebraic optimum
        R, t = alg[name]
        ok = R is not None and t is not None and np.all(np.isfinite(R))
        costs[name] = epipolar_cost(f1, f2, R, t, weights) if ok else NAN
    cert = [(costs[n], n) for n, (_, o) in outputs.items()
            if o.certified and not o.on_subset and math.isfinite(costs[n])]
    bounds = [o.lower_bound for _, o in outputs.values()  # a subset's bound is weaker: left out
              if o.lower_bound is not None and not o.on_subset and math.isfinite(o.lower_bound)]
    d_star = max(bounds) if bounds else NAN
    source = "certified"
    if not cert and bounds:  # e.g. status pure_rotation / ambiguous: the bound is still a bound
        cert = [(costs[n], n) for n, (_, o) in outputs.items()
                if not o.on_subset and math.isfinite(costs[n])
                and costs[n] - d_star <= max(BOUND_ABS_TOL, BOUND_REL_TOL * costs[n])]
        source = "bound"
    f_star, R_star, t_star = NAN, None, None
    if cert:
        f_star, best = min(cert)
        R_star, t_star = alg[best]
    else:
        source = ""
    rows = []
    for name, (family, out) in outputs.items():
        f = costs[name]
        rows.append({
            "method": name, "family": family, "status": out.status, "path": out.path,
            "certified": bool(out.certified),
            "self_optimal": "" if out.self_optimal is None else bool(out.self_optimal),
            "cost": f, "lower_bound": NAN if out.lower_bound is None else out.lower_bound,
            "f_star": f_star, "f_star_source": source, "d_star": d_star, "gap": f - f_star, "gap_bound": f - d_star,
            "rot_err_opt_deg": _angle_R(out.R, R_star), "trans_err_opt_deg": _angle_t(out.t, t_star),
            "rot_err_gt_deg": _angle_R(out.R, R_gt), "trans_err_gt_deg": _angle_t(out.t, t_gt),
            "pose_err_deg": pose_error_deg(_angle_R(out.R, R_gt), _angle_t(out.t, t_gt),
                                           out.R is None and R_gt is not None),
            "time_ms": 1e3 * out.time_s, "n_used": out.n_used,
        })
    return rows
