"""Geometric refinement (local/sampson.py) and its covariance (local/covariance.py)."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import exp_so3, tangent_basis
from relpose_ros.local import sampson as S
from relpose_ros.geometry.essential import essential, symmetric_candidates
from relpose_ros.geometry.residuals import sampson_angular
from relpose_ros.bench.metrics import direction_error_deg, rotation_error_deg

PX = 1.0 / 800.0  # the synthetic generator's pixel in radians


def _perturbed(inst, rng, scale=0.02):
    R = exp_so3(rng.normal(scale=scale, size=3)) @ inst.R
    t = inst.t + rng.normal(scale=2.5 * scale, size=3)
    return R, t / np.linalg.norm(t)


@pytest.mark.parametrize("metric", S.METRICS)
def test_jacobian_matches_finite_differences(metric):
    rng = np.random.default_rng(1)
    inst = make_instance(3, num_points=30, sigma_px=2.0, fov_deg=60)
    R, t = _perturbed(inst, rng)
    e, J = S.residuals_and_jacobian(inst.f1, inst.f2, R, t, metric)
    h, Jn = 1e-6, np.zeros_like(J)
    B = tangent_basis(t)
    for k in range(5):
        d = np.zeros(5)
        d[k] = h
        out = []
        for sgn in (1, -1):
            t2 = t + B @ (sgn * d[3:])
            out.append(S.residuals(inst.f1, inst.f2, exp_so3(sgn * d[:3]) @ R, t2 / np.linalg.norm(t2), metric))
        Jn[:, k] = (out[0] - out[1]) / (2 * h)
    assert np.abs(J - Jn).max() <= 1e-6 * np.abs(J).max()


def test_residual_definitions():
    """angular = degeneracy.sampson_angular up to sign; pinhole = the image-plane Sampson error."""
    inst = make_instance(4, num_points=40, sigma_px=1.0, fov_deg=60)
    R, t = _perturbed(inst, np.random.default_rng(2))
    E = essential(R, t)
    assert np.allclose(np.abs(S.residuals(inst.f1, inst.f2, R, t)), sampson_angular(inst.f1, inst.f2, E),
                       rtol=1e-12, atol=1e-15)
    x1, x2 = inst.f1 / inst.f1[:, 2:], inst.f2 / inst.f2[:, 2:]
    c = np.einsum("ij,ij->i", x1, x2 @ E.T)
    ref = c / np.sqrt(np.sum((x2 @ E.T)[:, :2] ** 2, 1) + np.sum((x1 @ E)[:, :2] ** 2, 1))
    assert np.allclose(S.residuals(inst.f1, inst.f2, R, t, "pinhole"), ref, rtol=1e-10, atol=1e-15)


def test_symmetric_candidates_share_the_geometric_cost():
    inst = make_instance(5, num_points=30, sigma_px=1.0)
    R, t = _perturbed(inst, np.random.default_rng(3))
    costs = [S.geometric_cost(inst.f1, inst.f2, Rk, tk, PX) for Rk, tk in symmetric_candidates(R, t)]
    assert np.ptp(costs) <= 1e-12 * max(costs)
    assert len(S.distinct_starts(symmetric_candidates(R, t))) == 1  # one refinement serves all four


@pytest.mark.parametrize("kind", ["cauchy", "huber", "squared"])  # truncated: no gradient 2 deg away
def test_noise_free_refinement_recovers_the_truth(kind):
    inst = make_instance(6, num_points=40, sigma_px=0.0, fov_deg=80)
    R, t = _perturbed(inst, np.random.default_rng(4))
    fit = S.refine_best(inst.f1, inst.f2, symmetric_candidates(R, t), PX, kind=kind, max_iter=50)
    assert rotation_error_deg(fit.R, inst.R) < 1e-6
    assert direction_error_deg(fit.t, inst.t) < 1e-5  # cheirality picked the sign
    assert fit.cheirality == 40


def test_refinement_lowers_the_cost_and_keeps_the_best_start():
    inst = make_instance(7, num_points=100, sigma_px=1.0, fov_deg=60, translation=0.2, max_depth=4)
    res = solve_relative_pose(inst.f1, inst.f2, refine=None)
    f0 = S.geometric_cost(inst.f1, inst.f2, res.R, res.t, PX, kind="huber")
    bad = (exp_so3(np.array([0.3, 0.0, 0.0])) @ res.R, res.t)
    starts = [bad, (res.R, res.t)]
    fit = S.refine_best(inst.f1, inst.f2, starts, PX, kind="huber")
    each = [S.refine(inst.f1, inst.f2, R, t, PX, kind="huber")[2] for R, t in starts]
    # screened (a few iterations per start, the best continues): the same minimum as refining each,
    # up to the LM stopping tolerance
    assert fit.cost < f0 and fit.cost == pytest.approx(min(each), rel=1e-7)
    assert each[fit.start] == pytest.approx(min(each), rel=1e-7)  # a start that reaches the minimum
    assert S.refine_best(inst.f1[:5], inst.f2[:5], [bad], PX) is None


def test_robust_loss_ignores_outliers():
    inst = make_instance(8, num_points=100, sigma_px=1.0, fov_deg=60, translation=0.5, max_depth=4,
                         outlier_ratio=0.3)
    ok = ~inst.outliers
    start = symmetric_candidates(*_perturbed(inst, np.random.default_rng(5), 0.002))  # ~0.2 deg
    clean = S.refine_best(inst.f1[ok], inst.f2[ok], start, PX, kind="squared")
    robust = S.refine_best(inst.f1, inst.f2, start, PX, kind="cauchy")
    plain = S.refine_best(inst.f1, inst.f2, start, PX, kind="squared")
    assert rotation_error_deg(robust.R, clean.R) < 0.5  # the outliers still pull (core pre-selects)
    assert rotation_error_deg(plain.R, inst.R) > 10 * rotation_error_deg(robust.R, inst.R)


def test_published_covariance_is_the_refinements():
    """The node publishes the refined pose with the Sampson covariance computed for it, not the
    epipolar cost's; an unrefined result keeps the epipolar Gauss-Newton covariance."""
    from relpose_ros.local.covariance import profile_widened, relative_pose_covariance, sampson_covariance
    from relpose_ros.ros.pose_covariance import pose_covariance

    inst = make_instance(2, num_points=100, sigma_px=1.0, fov_deg=60, translation=0.5, max_depth=4,
                         outlier_ratio=0.2)
    res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0)
    assert res.refined and res.covariance.shape == (6, 6)
    sel = res.info["refinement_support"]
    assert 70 <= sel <= 100
    C = pose_covariance(res, inst.f1, inst.f2)
    np.testing.assert_array_equal(C, res.covariance)
    assert not np.allclose(C, relative_pose_covariance(inst.f1[res.inliers], inst.f2[res.inliers], res.R, res.t))
    assert np.all(np.linalg.eigvalsh(C[3:, 3:]) > 0) and C[:3, :3] @ res.t @ res.t > 1e3
    plain = solve_relative_pose(inst.f1[~inst.outliers], inst.f2[~inst.outliers], refine=None)
    assert plain.covariance is None
    np.testing.assert_allclose(pose_covariance(plain, inst.f1[~inst.outliers], inst.f2[~inst.outliers]),
                               relative_pose_covariance(inst.f1[~inst.outliers], inst.f2[~inst.outliers],
                                                        plain.R, plain.t))
    f1, f2 = inst.f1[~inst.outliers], inst.f2[~inst.outliers]
    full = solve_relative_pose(f1, f2)
    local = sampson_covariance(f1, f2, full.R, full.t, scale=None, kind="squared")
    wide, factors = profile_widened(f1, f2, full.R, full.t, local, None, None, "squared")
    np.testing.assert_allclose(full.covariance, wide)  # least squares: the local one, widened to its profile
    np.testing.assert_allclose(full.info["covariance_widening"], factors, rtol=1e-9)


def test_linalg_pinv_is_numpys_on_leverage_matrices():
    """The leverages' pseudo-inverse (direct LAPACK) against numpy.linalg.pinv, full rank and rank 4."""
    from relpose_ros import linalg

    rng = np.random.default_rng(5)
    for k in range(50):
        J, v = rng.normal(size=(40, 5)), rng.random(40)
        if k % 2:
            J[:, 4] = J[:, 3]
        A = J.T @ (v[:, None] * J)
        np.testing.assert_allclose(linalg.pinv(A), np.linalg.pinv(A), rtol=1e-9, atol=1e-9 * np.abs(A).max() ** -1)
    assert np.array_equal(linalg.pinv(np.zeros((5, 5))), np.zeros((5, 5)))
