"""Statistical checks of the geometric refinement: covariance calibration, the refinement stage."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from relpose_ros.bench.metrics import rotation_error_deg
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import log_so3, tangent_basis
from relpose_ros.local import sampson as S
from relpose_ros.local.covariance import direction_sigma_deg, sampson_covariance
from relpose_ros.local.refinement import refine_certified
from relpose_ros.robust.options import RobustOptions

PX = 1.0 / 800.0


@pytest.mark.parametrize("kind", ["squared", "huber"])
def test_covariance_coverage(kind):
    """1σ/2σ/3σ regions (chi² with 3 dof for rotation, 2 for the direction) hold the truth about
    as often as they should (68/95/99.7%); 120 instances, so +-0.1 at 1σ."""
    m_rot, m_dir = [], []
    for s in range(120):
        inst = make_instance(s, num_points=100, sigma_px=1.0, fov_deg=60, translation=1.0, max_depth=4)
        fit = S.refine_best(inst.f1, inst.f2, [(inst.R, inst.t)], PX, kind=kind)
        cov = sampson_covariance(inst.f1, inst.f2, fit.R, fit.t, scale=None if kind == "squared" else PX,
                                 kind=kind)
        d = log_so3(inst.R @ fit.R.T)
        m_rot.append(d @ np.linalg.solve(cov[3:, 3:], d))
        B = tangent_basis(fit.t)
        u = B.T @ inst.t
        m_dir.append(u @ np.linalg.solve(B.T @ cov[:3, :3] @ B, u))
        assert cov[:3, :3] @ fit.t @ fit.t > 1e3  # scale: unobservable along t
    for m, dof in ((m_rot, 3), (m_dir, 2)):
        cover = [np.mean(np.asarray(m) <= scipy.stats.chi2.ppf(p, dof)) for p in (0.6827, 0.9545)]
        assert abs(cover[0] - 0.6827) < 0.12 and cover[1] > 0.85, (kind, dof, cover)
    assert 0 < direction_sigma_deg(cov, fit.t) < 5.0


def test_small_baseline_direction_regions_follow_the_profile(monkeypatch):
    """At 1.5 cm the cost over the direction is far flatter a few sigma out than at the optimum: the
    published (profile-widened) 2σ/3σ direction regions of the full pipeline hold the truth much
    more often than the local covariance it widened (77/94% vs 61/77% on these seeds with the pooled
    floor in the local one; 71/84% vs 55/71% before it, docs/accuracy.md)."""
    from relpose_ros import core
    from relpose_ros.bench.coverage import coverage, mahalanobis

    seen = {}
    widened = core._widened

    def spy(problem, ref, w, robust, cov):
        seen["local"] = cov
        return widened(problem, ref, w, robust, cov)

    monkeypatch.setattr(core, "_widened", spy)
    wide, local = [], []
    for s in range(100):
        inst = make_instance(s, num_points=100, sigma_px=1.0, fov_deg=60, translation=0.015, min_depth=1,
                             max_depth=4)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0)
        if res.R is None or res.status in ("pure_rotation", "ambiguous"):
            continue
        wide.append(mahalanobis(res.covariance, res.R, res.t, inst.R, inst.t)[1])
        local.append(mahalanobis(seen["local"], res.R, res.t, inst.R, inst.t)[1])
    assert len(wide) >= 40
    cw, cl = coverage(wide, 2), coverage(local, 2)
    assert cw[1] >= cl[1] + 0.08 and cw[2] >= cl[2] + 0.06 and cw[1] >= 0.62, (cw, cl)


def test_narrow_fov_coverage_with_the_pooled_floor():
    """FOV 20 deg at f 1500 px with 30% outliers, 100 seeds: the sandwich alone held the truth inside
    the rotation 2σ / 3σ regions in 81 / 91% of the instances and the direction's in 83 / 92% (its
    meat rests on the few pairs that fix the rotation-translation coupling); with the pooled floor
    88 / 96% and 89 / 98% (docs/accuracy.md, ideal 95.4 / 99.7%)."""
    from relpose_ros.bench.coverage import run_cell
    from relpose_ros.bench.sweeps import accuracy_cells

    (grid, setting), = [c for c in accuracy_cells(["narrow_fov"])
                        if c[1]["fov_deg"] == 20.0 and c[1]["outlier_ratio"] == 0.3]
    out = run_cell(grid, setting, 100, False)
    rot, dirn = out["published"]["rotation"], out["published"]["direction"]
    assert out["n"] >= 95
    assert rot[1] >= 0.85 and dirn[1] >= 0.86 and min(rot[2], dirn[2]) >= 0.93, (rot, dirn)


def test_refinement_stage_is_more_accurate_than_the_certified_optimum():
    gain, outl = [], []
    for s in range(8):
        inst = make_instance(s, num_points=100, sigma_px=1.0, fov_deg=30, translation=0.2, max_depth=4,
                             outlier_ratio=0.3, focal_px=1500.0)
        th = 1.0 / 1500.0
        res = solve_relative_pose(inst.f1, inst.f2, "auto", robust="ransac",
                                      robust_options=RobustOptions(threshold=th))
        ref = refine_certified(inst.f1, inst.f2, res.R, res.t, th)
        gain.append(rotation_error_deg(res.R, inst.R) - rotation_error_deg(ref.R, inst.R))
        outl.append(np.mean(ref.inliers[inst.outliers]))
        assert ref.support.sum() >= ref.inliers.sum() and abs(ref.rotation_change_deg) < 5
    assert np.median(gain) > 0 and max(outl) < 0.1
