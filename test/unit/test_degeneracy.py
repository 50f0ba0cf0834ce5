"""Pure rotation and ambiguity detection. Seeded; SDP only where certification matters."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.certificate.shor40.lifting import data_matrix
from relpose_ros.degeneracy.classify import classify
from relpose_ros.degeneracy.planar import planar_test
from relpose_ros.degeneracy.pure_rotation import parallax_test
from relpose_ros.degeneracy.stats import CAP_MARGIN, capped_parallax_F, f_quantile, tail_caps
from relpose_ros.geometry.so3 import exp_so3, kabsch, rotation_angle_deg, skew
from relpose_ros.local.eigensolver import eigensolver
from relpose_ros.local.linear import eight_point
from relpose_ros.local.refinement import support_window
from relpose_ros.problem import validate_bearings
from relpose_ros.data.synthetic import make_instance

PURE = dict(translation=0.0005, min_depth=3.5, max_depth=4.5)  # 0.5 mm at ~4 m


def _local(inst):
    p = validate_bearings(inst.f1, inst.f2)
    C = data_matrix(p)
    R, t = eigensolver(C, eight_point(p)[0])
    return p, C, R, t


def test_kabsch_is_the_global_minimizer():
    rng = np.random.default_rng(0)
    inst = make_instance(0, 50, **PURE)
    w = rng.uniform(0.5, 2, 50)
    R = kabsch(inst.f1, inst.f2, w)
    f = lambda Q: float(w @ np.sum((inst.f1 - inst.f2 @ Q.T) ** 2, axis=1))  # noqa: E731
    assert all(f(R) <= f(R @ exp_so3(rng.normal(scale=s, size=3))) for s in (1e-4, 1e-2, 1) for _ in range(20))
    assert abs(np.linalg.det(R) - 1) < 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_pure_rotation_flagged_not_certified(seed):
    inst = make_instance(seed, 100, **PURE)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig")
    assert res.status == "pure_rotation" and not res.certified
    assert res.info["translation_observable"] is False
    assert rotation_angle_deg(res.R, inst.R) < 0.1


def test_pure_rotation_sdp_never_certified_with_translation():
    inst = make_instance(3, 60, **PURE)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "pure_rotation" and not res.certified
    assert rotation_angle_deg(res.R, inst.R) < 0.1


@pytest.mark.parametrize("seed", range(3))
def test_auto_settles_on_a_certified_pure_rotation_without_the_sdp(seed):
    """A pure rotation whose optimum the closed-form dual already certifies ends the auto search there
    (the reported Kabsch rotation's higher cost must not send it on to the SDP): same label, rotation
    and unobservable-translation figures as the SDP's."""
    inst = make_instance(seed, 100, **PURE)
    auto = solve_relative_pose(inst.f1, inst.f2, method="auto")
    sdp = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert auto.method == "fast" and auto.optimum_certified
    assert auto.status == sdp.status == "pure_rotation" and not auto.certified
    assert rotation_angle_deg(auto.R, sdp.R) < 1e-6
    assert verify_certificate(inst.f1, inst.f2, auto) == pytest.approx(auto.lower_bound, rel=0, abs=1e-12)


def test_pure_rotation_with_outliers_via_ransac():
    inst = make_instance(4, 200, outlier_ratio=0.3, **PURE)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    assert res.status == "pure_rotation" and not res.certified
    assert res.info["consensus_model"] == "rotation"
    assert np.sum(res.inliers & inst.outliers) <= 1
    assert rotation_angle_deg(res.R, inst.R) < 0.1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_generic_motion_not_flagged(seed):
    inst = make_instance(seed, 100)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig")
    assert res.status == "uncertified"
    # every pair's terms are clipped at the noise tail, which bounds F by ~CAP_MARGIN x the threshold
    assert res.info["parallax_F"] > 0.5 * CAP_MARGIN * res.info["parallax_F_threshold"]


def test_generic_sdp_still_certified():
    inst = make_instance(1, 10)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "certified" and res.certified


def test_parallax_statistic_near_one_under_pure_rotation():
    for s in range(3):
        p, _, R, t = _local(make_instance(s, 200, **PURE))
        assert 0.7 < parallax_test(p, R, t)["parallax_F"] < 1.3


def test_planar_noise_free_is_ambiguous_not_certified():
    inst = make_instance(3, 30, sigma_px=0.0, planar=True)  # its two plane solutions both fit exactly
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "ambiguous" and not res.certified


def test_planar_test_sets_aside_a_mismatch_on_its_epipolar_line():
    """One mismatch slid along its epipolar line fits E but drags the linear homography off; the
    plane is still recognised, with that pair set aside."""
    inst = make_instance(0, 60, 0.5, planar=True)
    f1, f2 = inst.f1.copy(), inst.f2.copy()
    E = skew(inst.t) @ inst.R
    line = E @ f2[0]  # f1 . line = 0 on the epipolar line of f2[0]
    d = np.cross(line, f1[0])
    f1[0] = f1[0] + 0.3 * d / np.linalg.norm(d)  # ~0.3 rad along the line, no epipolar error
    f1[0] /= np.linalg.norm(f1[0])
    p = validate_bearings(f1, f2)
    par = parallax_test(p, inst.R, inst.t)
    plain = planar_test(p, par["epipolar_sampson_cost"], homography=None)
    assert plain["planar"] and plain.get("homography_outliers") == 1


def test_support_window_between_one_and_three_thresholds():
    rng = np.random.default_rng(0)
    e = np.abs(rng.normal(scale=1.0, size=2000))
    assert support_window(e, 1.0) == pytest.approx(3.0)  # noise at the threshold: window 3 sigma
    assert support_window(e, 3.0) == pytest.approx(3.0, rel=0.1)  # a 3-sigma threshold: about itself
    assert support_window(e, 0.2) == pytest.approx(0.6)  # noise above the threshold: capped at 3 thresholds


def test_five_pairs_ambiguous():
    inst = make_instance(2, 5)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp", min_pairs=5)
    assert res.status == "ambiguous" and not res.certified


def test_solution_rank_above_four_is_ambiguous():
    p, C, R, t = _local(make_instance(1, 30))
    assert classify(p, R, t, solution_rank=4).status is None
    assert classify(p, R, t, solution_rank=6).status == "ambiguous"


@pytest.mark.parametrize("robust", ["ransac", "gnc"])
def test_pure_rotation_with_outliers_never_certified_fast(robust):
    for seed in range(2):
        inst = make_instance(seed, 200, outlier_ratio=0.2, **PURE)
        res = solve_relative_pose(inst.f1, inst.f2, method="fast", robust=robust)
        assert res.status == "pure_rotation" and not res.certified
        assert rotation_angle_deg(res.R, inst.R) < 0.1


def test_small_n_pure_rotation_rarely_certified_with_a_translation():
    """N = 10, |t| = 0.5 mm at ~4 m: at most 2 of 40 seeded pure rotations may come back certified
    (meaningless t; 1 with the F cap of 10, 7 with the earlier cap of 5), while generic seed-default
    motion is flagged at most twice in 40 (1 measured)."""
    pure = dict(num_points=10, translation=0.0005, min_depth=3.5, max_depth=4.5)
    certified = sum(solve_relative_pose(i.f1, i.f2, method="fast").certified
                    for i in (make_instance(s, **pure) for s in range(40)))
    flagged = sum(solve_relative_pose(i.f1, i.f2, method="fast").status == "pure_rotation"
                  for i in (make_instance(s, num_points=10) for s in range(40)))
    assert certified <= 2 and flagged <= 2


def _rotation_residuals(rng, m, sigma=1e-3):
    """r2, e2 of a pure rotation's inliers: 2-dof rotation residual with variance 2 sigma^2 per
    axis, 1-dof Sampson error with variance sigma^2."""
    return 2 * sigma**2 * rng.chisquare(2, m), sigma**2 * rng.chisquare(1, m)


def test_capped_F_one_outlier_does_not_hide_a_pure_rotation():
    rng = np.random.default_rng(0)
    m = 200
    r2, e2 = _rotation_residuals(rng, m)
    r2[0] = (40e-3) ** 2  # one pair 40 sigma off the rotation model, absorbed by the Sampson fit
    q = f_quantile(0.99, 2 * m - 3, m - 5)
    w = np.ones(m)
    plain = (r2.sum() / (2 * (2 * m - 3))) / (e2.sum() / (m - 5))
    assert plain > q  # the plain ratio calls it parallax
    assert capped_parallax_F(r2, e2, w, q, 1.0) <= q


def test_capped_F_keeps_spread_parallax_and_noise_free_motion():
    rng = np.random.default_rng(1)
    m = 100
    q = f_quantile(0.99, 2 * m - 3, m - 5)
    r2, e2 = _rotation_residuals(rng, m)
    r2 += (3e-3) ** 2  # 3 sigma of parallax on every pair
    assert capped_parallax_F(r2, e2, np.ones(m), q, 1.0) > 2 * q
    # noise-free generic motion: every term clipped at the noise floor, F stays far above q
    assert capped_parallax_F(np.full(m, 1e-4), np.zeros(m), np.ones(m), q, 1.0) > 0.5 * CAP_MARGIN * q


def test_tail_caps_margin_at_small_m():
    for m in (8, 10, 30, 300):
        q = f_quantile(0.99, 2 * m - 3, m - 5)
        x_rot, x_epi = tail_caps(m, q)
        assert m * x_rot / (2 * m - 3) >= CAP_MARGIN * q * (1 - 1e-12)
        assert x_epi > 6.6  # above the 99% chi-square(1) quantile
