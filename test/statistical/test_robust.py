"""Robust mode: LO-MSAC consensus, GNC-TLS, certificate on the inlier set. Seeded.

Most cases use method "8pt+eig" (the consensus is the point, not the certificate); a few use the
certified SDP path on small N.
"""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.robust.gnc import tls_weights
from relpose_ros.robust.five_point import five_point
from relpose_ros.data.synthetic import make_instance
from relpose_ros.robust.options import RobustOptions
from oracles import sampson_many


def _mask_quality(res, inst):
    m = res.inliers
    recall = np.sum(m & ~inst.outliers) / np.sum(~inst.outliers)
    precision = np.sum(m & ~inst.outliers) / max(1, np.sum(m))
    return recall, precision


def test_bad_robust_value_raises():
    inst = make_instance(0, 20)
    for bad in ("RANSAC", "lmeds", 1, True):
        with pytest.raises(ValueError):
            solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust=bad)


def test_five_point_exact_on_noise_free_data():
    inst = make_instance(3, 20, sigma_px=0.0)
    Es = five_point(inst.f1[:5], inst.f2[:5])
    assert len(Es) >= 1
    assert sampson_many(inst.f1, inst.f2, Es).max(axis=1).min() < 1e-8


def test_five_point_handles_bearings_behind_image_plane():
    inst = make_instance(4, 20, sigma_px=0.0)
    Q = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # rotate both cameras by pi about x
    f1, f2 = inst.f1 @ Q.T, inst.f2 @ Q.T  # all f_z < 0 now
    Es = five_point(f1[:5], f2[:5])
    assert sampson_many(f1, f2, Es).max(axis=1).min() < 1e-8


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ransac_30_percent_outliers(seed):
    inst = make_instance(seed, 150, outlier_ratio=0.3)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    assert res.inliers.shape == (150,) and res.inliers.dtype == bool
    assert res.num_pairs == 150 and res.info["num_inliers"] == res.inliers.sum()
    recall, precision = _mask_quality(res, inst)
    assert recall > 0.95 and precision > 0.95
    assert rotation_angle_deg(res.R, inst.R) < 0.2
    assert res.info["consensus_model"] == "essential"


def test_ransac_60_percent_outliers():
    inst = make_instance(5, 200, outlier_ratio=0.6)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    recall, precision = _mask_quality(res, inst)
    assert recall > 0.9 and precision > 0.9
    assert rotation_angle_deg(res.R, inst.R) < 0.3


def test_ransac_is_deterministic():
    inst = make_instance(7, 100, outlier_ratio=0.3)
    a = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    b = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    assert np.array_equal(a.inliers, b.inliers) and np.allclose(a.R, b.R)
    c = solve_relative_pose(inst.f1, inst.f2, "8pt+eig", robust="ransac", robust_options=RobustOptions(seed=1))
    assert abs(int(c.inliers.sum()) - int(a.inliers.sum())) <= 5


def test_ransac_certified_and_verified_on_inlier_set():
    inst = make_instance(11, 40, outlier_ratio=0.3)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp", robust="ransac")
    assert res.status == "certified" and res.certified
    assert rotation_angle_deg(res.R, inst.R) < 0.5
    lb = verify_certificate(inst.f1, inst.f2, res)
    assert abs(lb - res.lower_bound) <= 1e-12 + 1e-9 * abs(res.lower_bound)
    # the certificate is about the inlier set: without two of its pairs the bound drops
    fewer = res.inliers_certified.copy()
    fewer[np.flatnonzero(fewer)[:2]] = False
    lb_fewer = verify_certificate(inst.f1, inst.f2, dataclasses_replace(res, inliers_certified=fewer))
    assert lb_fewer < res.lower_bound - 1e-3 * res.cost


def dataclasses_replace(res, **kw):
    import dataclasses

    return dataclasses.replace(res, **kw)


def test_ransac_with_user_weights_keeps_them_on_the_subset():
    inst = make_instance(12, 60, outlier_ratio=0.2)
    w = np.linspace(0.5, 2.0, 60)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp", weights=w, robust="ransac")
    assert res.certificate is not None
    assert np.allclose(res.certificate.weights, w[res.inliers])
    lb = verify_certificate(inst.f1, inst.f2, res)
    assert abs(lb - res.lower_bound) <= 1e-12 + 1e-9 * abs(res.lower_bound)


def test_ransac_too_few_pairs_is_not_certified():
    inst = make_instance(13, 6)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp", robust="ransac")
    assert not res.certified and res.status == "insufficient_data"


def test_tls_weights_limits():
    e = np.array([0.0, 1e-3, 1.0])
    w = tls_weights(e, 2e-3, 1e6)
    assert np.allclose(w, [1, 1, 0])
    w0 = tls_weights(e, 2e-3, 1e-6)
    assert np.all((w0 >= 0) & (w0 <= 1))
    # just inside the (mu + 1) / mu c^2 boundary the update is a vanishing positive number: zeroed,
    # so the inner solve's weights stay inside problem_data.WEIGHT_RANGE
    mu, c = 1.0, 2e-3
    w_edge = tls_weights(np.array([np.sqrt(2.0) * c * (1 - 1e-15)]), c, mu)
    assert w_edge[0] == 0.0


def test_gnc_low_outlier_rate():
    # the contract: inner solves counted, uncertified method -> no inner solve certified
    inst = make_instance(1, 100, outlier_ratio=0.05)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="gnc")
    assert res.info["robust"] == "gnc"
    assert res.info["gnc_inner_solves"] >= 2 and res.info["gnc_inner_certified"] == 0
    recall, precision = _mask_quality(res, inst)
    assert recall > 0.9 and precision > 0.9
    assert rotation_angle_deg(res.R, inst.R) < 0.3


def test_gnc_inner_solves_are_certified_with_sdp():
    inst = make_instance(1, 20, outlier_ratio=0.1)
    opt = RobustOptions(gnc_factor=4.0, gnc_max_iterations=7)
    res = solve_relative_pose(inst.f1, inst.f2, "sdp", robust="gnc", robust_options=opt)
    n, k = res.info["gnc_inner_solves"], res.info["gnc_inner_certified"]
    assert 2 <= n <= 9 and 0 < k <= n  # all-pairs + consensus start + at most 7 rounds
    if res.certified:
        lb = verify_certificate(inst.f1, inst.f2, res)
        assert abs(lb - res.lower_bound) <= 1e-12 + 1e-9 * abs(res.lower_bound)


@pytest.mark.parametrize("seed", [50002, 50004, 50005, 50007])
def test_gnc_30_percent_outliers_recovers_rotation(seed):
    # seeds where the textbook GNC-TLS (all-pairs start, mu0 from max e^2) ends 2-11 deg off
    inst = make_instance(seed, 200, sigma_px=0.5, outlier_ratio=0.3)
    res = solve_relative_pose(inst.f1, inst.f2, method="fast", robust="gnc")
    assert rotation_angle_deg(res.R, inst.R) < 0.5
    recall, precision = _mask_quality(res, inst)
    assert recall > 0.95 and precision > 0.95
    assert res.info["gnc_rounds"] >= 1 and res.info["gnc_inner_solves"] >= 3
    assert 0 <= res.info["gnc_inner_certified"] <= res.info["gnc_inner_solves"]
    if res.certified:  # the certificate refers to res.inliers
        lb = verify_certificate(inst.f1, inst.f2, res)
        assert abs(lb - res.lower_bound) <= 1e-12 + 1e-9 * abs(res.lower_bound)


def test_gnc_textbook_start_is_kept_and_rejects_bad_start():
    from relpose_ros.robust.gnc import run_gnc
    from relpose_ros.problem import validate_bearings

    inst = make_instance(1, 60, outlier_ratio=0.05)
    p = validate_bearings(inst.f1, inst.f2, None)
    solve = lambda a, b, weights=None: solve_relative_pose(a, b, method="8pt+eig", weights=weights)
    res = run_gnc(p, solve, start="allpairs", mu0_quantile=1.0)
    assert res.info["gnc_start"] == "allpairs" and "gnc_start_samples" not in res.info
    with pytest.raises(ValueError):
        run_gnc(p, solve, start="random")


def test_ransac_uses_the_method_passed_fast():
    inst = make_instance(14, 200, outlier_ratio=0.3)
    res = solve_relative_pose(inst.f1, inst.f2, method="fast", robust="ransac")
    assert res.method.startswith("fast") and res.status == "certified"
    assert rotation_angle_deg(res.R, inst.R) < 0.1
    lb = verify_certificate(inst.f1, inst.f2, res)
    assert abs(lb - res.lower_bound) <= 1e-12 + 1e-9 * abs(res.lower_bound)
