"""A second minimum of the geometric cost within noise makes the result ambiguous (degeneracy/basins.py)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.cheirality import determined_behind
from relpose_ros.degeneracy.basins import _COVERED_QUANTILE, _LR_QUANTILE, basin_minima, basin_starts, second_basin
from relpose_ros.geometry.essential import symmetric_candidates
from relpose_ros.geometry.so3 import direction_angle_deg, exp_so3, rotation_angle_deg
from relpose_ros.local.covariance import _embed, tangent_covariance
from robust_oracle import pose_offset
from relpose_ros.local.refinement import DEFAULT_LOSS
from relpose_ros.local.sampson import geometric_cost, residuals

F = 800.0
SMALL_BASELINE = dict(num_points=100, sigma_px=1.0, fov_deg=60, min_depth=1, max_depth=4, translation=0.015,
                      focal_px=F)


def test_pose_offset_is_the_log_map_and_antipodes_are_far():
    rng = np.random.default_rng(0)
    R0 = exp_so3(rng.normal(size=3))
    t0 = rng.normal(size=3)
    t0 /= np.linalg.norm(t0)
    w = np.array([0.01, -0.02, 0.03])
    d = pose_offset(R0, t0, exp_so3(w) @ R0, t0)
    assert np.allclose(d[:3], w) and np.allclose(d[3:], 0)
    assert np.isclose(np.linalg.norm(pose_offset(R0, t0, R0, -t0)[3:]), np.pi)
    u = np.cross(t0, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    t = np.cos(0.3) * t0 + np.sin(0.3) * u  # 0.3 rad along the sphere
    assert np.isclose(np.linalg.norm(pose_offset(R0, t0, R0, t)[3:]), 0.3)


def test_compiled_log_so3_matches_the_numpy_oracle():
    """geometry.so3.log_so3 (compiled) against the numpy oracle, generic angles, near 0 and near pi."""
    from robust_oracle import log_so3 as oracle
    from relpose_ros.geometry.so3 import log_so3

    rng = np.random.default_rng(5)
    for k in range(300):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        th = [rng.uniform(0.0, np.pi), 10.0 ** rng.uniform(-12, -7), np.pi - 10.0 ** rng.uniform(-9, -4)][k % 3]
        R = exp_so3(th * axis)
        np.testing.assert_allclose(log_so3(R), oracle(R), rtol=1e-9, atol=1e-12)
        if th < np.pi - 1e-3:  # within 1e-4 of pi both take the axis from R + I, accurate to ~(pi - th)
            np.testing.assert_allclose(exp_so3(log_so3(R)), R, atol=1e-9)


def test_compiled_uncovered_distance_matches_pose_offset():
    """compiled.geometry.uncovered_mahalanobis2 against its definition (pose_offset over the 4 symmetric
    copies): the minimum to 1e-9 relative when no copy is covered, -1 as soon as one is."""
    from relpose_ros.compiled.geometry import uncovered_mahalanobis2

    rng = np.random.default_rng(3)
    for k in range(200):
        R0 = exp_so3(rng.normal(size=3))
        t0 = rng.normal(size=3)
        A = rng.normal(size=(5, 5))
        S_inv = A @ A.T + 1e-3 * np.eye(5)
        scale = [1e-4, 1e-2, 0.5, 3.0][k % 4]  # near the pose (its twisted copy is ~pi away) to far
        R = exp_so3(scale * rng.normal(size=3)) @ R0
        t = t0 / np.linalg.norm(t0) + scale * rng.normal(size=3)
        if k % 10 == 0:
            t = -t0  # the antipode itself: pi away along the tangent basis' first vector
        t = t / np.linalg.norm(t)  # poses as the minima hold them (symmetric_candidates needs a unit t)
        ref = [float(x @ S_inv @ x) for x in (pose_offset(R0, t0, Rc, tc) for Rc, tc in symmetric_candidates(R, t))]
        assert uncovered_mahalanobis2(R0, t0, S_inv, R, t, -1.0) == pytest.approx(min(ref), rel=1e-9, abs=1e-18)
        bound = float(np.median(ref))
        assert (uncovered_mahalanobis2(R0, t0, S_inv, R, t, bound) == -1.0) == (min(ref) <= bound)


def test_tangent_covariance_inverts_the_embedding():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    S5 = A @ A.T
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    assert np.allclose(tangent_covariance(_embed(S5, t, 1e4), t), S5)


def _flagged(seeds, threshold_px):
    out = []
    for s in seeds:
        inst = make_instance(s, **SMALL_BASELINE)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=F, threshold_px=threshold_px)
        if "second_basin" in res.info:
            out.append((inst, res))
    return out


def test_small_baseline_second_minimum_is_ambiguous_and_recomputable():
    """At 1.5 cm some instances have a second basin within noise: ambiguous, never certified, with the
    alternative's cost and distance recomputable from the returned poses."""
    flagged = _flagged(range(8), 1.0)
    assert flagged, "no second basin found in 8 small-baseline instances"
    q_lr, q_cov = scipy.stats.chi2.ppf(0.99, 5), scipy.stats.chi2.ppf(0.9973, 5)
    for inst, res in flagged:
        assert res.status == "ambiguous" and not res.certified and len(res.alternatives) == 1
        info = res.info["second_basin"]
        # the published pose is the lower of the two minima, unless the lower one is less physical
        assert info["delta_sigma2"] >= 0.0 or info["behind"][0] > info["behind"][1]
        assert info["delta_sigma2"] <= q_lr and info["mahalanobis2"] > q_cov
        Ra, ta = res.alternatives[0]
        sup = inst.f1, inst.f2
        e = residuals(*sup, res.R, res.t)
        # both minima explain all pairs alike: their robust costs within 20% of the residual sum
        assert abs(geometric_cost(*sup, Ra, ta, 3.0 / F, kind=DEFAULT_LOSS)
                   - geometric_cost(*sup, res.R, res.t, 3.0 / F, kind=DEFAULT_LOSS)) < 0.2 * float(e @ e)
        assert rotation_angle_deg(res.R, inst.R) < 2.0  # rotation is determined, the direction is not


@pytest.mark.parametrize("T", [0.2, 1.0])
def test_generic_baselines_have_no_basin_starts_and_stay_certified(T):
    inst = make_instance(0, **dict(SMALL_BASELINE, translation=T))
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=F)
    assert res.status == "certified" and "second_basin" not in res.info
    sel = res.inliers
    assert basin_starts(inst.f1[sel], inst.f2[sel], res.R_certified, res.R, res.t) == []


def test_second_basin_rejects_a_covered_or_costly_minimum():
    """Starts that converge into the published basin give minima inside its 3 sigma region: None. A
    distant pose competes only while its cost is within the likelihood-ratio quantile."""
    inst = make_instance(0, **dict(SMALL_BASELINE, translation=0.2))
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=F)
    sel = res.inliers
    f1, f2 = inst.f1[sel], inst.f2[sel]
    c = geometric_cost(f1, f2, res.R, res.t, 3.0 / F, kind=DEFAULT_LOSS)
    near = (exp_so3(np.array([1e-4, 0, 0])) @ res.R, res.t)
    far = (exp_so3(np.array([0.2, -0.1, 0.3])) @ res.R, res.t[[1, 2, 0]])
    minima = basin_minima(f1, f2, [near, far], 3.0 / F)
    S5_inv = np.linalg.pinv(tangent_covariance(res.covariance, res.t))
    for Ra, ta, _ in minima:  # both starts end in the published basin
        assert min(float(x @ S5_inv @ x) for x in (pose_offset(res.R, res.t, Rc, tc)
                                                   for Rc, tc in symmetric_candidates(Ra, ta))) <= _COVERED_QUANTILE
    assert second_basin(f1, f2, res.R, res.t, res.covariance, c, minima) is None
    e = residuals(f1, f2, res.R, res.t)
    sigma2 = float(e @ e) / (len(e) - 5)
    Rf, tf = exp_so3(np.array([0.0, 0.0, 0.05])) @ res.R, res.t  # 2.9 deg away: far outside the covariance
    for delta, competes in ((0.5 * _LR_QUANTILE, True), (1.5 * _LR_QUANTILE, False)):
        for k in (0.01, 1.0, 100.0):  # uniform weights change the units of the costs only
            wk = np.full(len(f1), k)
            got = second_basin(f1, f2, res.R, res.t, res.covariance, k * c, [(Rf, tf, k * (c + delta * sigma2))], wk)
            assert (got is not None) == competes
            if competes:
                assert np.isclose(got["delta_sigma2"], delta) and got["mahalanobis2"] > _COVERED_QUANTILE


def test_a_lower_minimum_is_published_and_a_rejected_former_pose_is_no_alternative():
    """When the refinement kept the higher of two minima, the lower one is published; the former pose
    is an alternative only if the data cannot reject it (here its cost is beyond the quantile above).
    Here a third minimum, nearer the truth but with fewer pairs in front of the cameras than the
    published one (low parallax), still fits within noise: ambiguous, with that minimum as alternative."""
    inst = make_instance(18, **dict(SMALL_BASELINE, outlier_ratio=0.3))
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=F, threshold_px=1.0)
    drop = res.info["refinement_basin_drop_sigma2"]
    assert drop > scipy.stats.chi2.ppf(0.99, 5)
    assert res.status == "ambiguous" and not res.certified and len(res.alternatives) == 1
    info = res.info["second_basin"]
    assert 0.0 <= info["delta_sigma2"] <= scipy.stats.chi2.ppf(0.99, 5) < drop  # not the former pose
    (Ra, ta), = res.alternatives
    assert direction_angle_deg(ta, inst.t) < direction_angle_deg(res.t, inst.t)
    # fewer pairs in front than the published pose, but those it loses have a parallax within noise:
    # not known to lie behind, so they do not count against it
    front, front0 = (int(x) for x in info["cheirality"].split("/"))
    assert front >= 0.9 * front0
    # the noise level behind "known to lie behind" does not depend on the scale of uniform weights
    sel = res.inliers
    f1, f2 = inst.f1[sel], inst.f2[sel]
    c = geometric_cost(f1, f2, res.R, res.t, 1.0 / F, kind=DEFAULT_LOSS)
    e = residuals(f1, f2, res.R, res.t)
    sigma2 = float(e @ e) / (len(e) - 5)
    got = [second_basin(f1, f2, res.R, res.t, res.covariance, k * c, [(Ra, ta, k * (c + sigma2))], np.full(len(e), k))
           for k in (0.01, 1.0, 100.0)]
    assert all(g is not None for g in got) and len({g["cheirality"] for g in got}) == 1
    # the certificate refers to the algebraic optimum, untouched by the move: its bound recomputes
    assert np.isclose(verify_certificate(inst.f1, inst.f2, res), res.lower_bound, rtol=1e-9, atol=1e-14)


def test_determined_behind_counts_only_pairs_with_parallax_beyond_noise():
    """A pose with t reversed puts every point behind the cameras: all pairs count against it at a
    real parallax, none when the parallax threshold is above every ray angle."""
    inst = make_instance(0, **dict(SMALL_BASELINE, translation=1.0))
    f1, f2 = inst.f1, inst.f2
    assert determined_behind(f1, f2, inst.R, inst.t, 0.0) <= 2  # noise at the far points only
    flipped = determined_behind(f1, f2, inst.R, -inst.t, 0.0)
    assert flipped >= len(f1) - 2
    parallax = np.linalg.norm(np.cross(f1, f2 @ inst.R.T), axis=1)
    assert determined_behind(f1, f2, inst.R, -inst.t, float(np.median(parallax))) == pytest.approx(flipped / 2, abs=2)
    assert determined_behind(f1, f2, inst.R, -inst.t, float(parallax.max())) == 0
