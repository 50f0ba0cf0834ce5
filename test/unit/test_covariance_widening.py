"""The published covariance's direction widened to the profile of the cost (local/covariance.py
profile_widened, compiled kernel compiled/sampson.py widen_direction) against a numpy oracle."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import exp_so3, tangent_basis
from relpose_ros.local import covariance as C
from relpose_ros.local import sampson as S

FOCAL = 800.0
SCALE = 2.0 / FOCAL  # a Huber scale of 2 px


def _fitted(seed: int, T: float):
    """Outlier-free instance, its Huber Sampson optimum and the sandwich covariance there."""
    inst = make_instance(seed, num_points=100, sigma_px=1.0, fov_deg=60, translation=T, min_depth=1, max_depth=4,
                         focal_px=FOCAL)
    fit = S.refine_best(inst.f1, inst.f2, [(inst.R, inst.t)], SCALE, None, "huber", "angular", 100)
    cov = C.sampson_covariance(inst.f1, inst.f2, fit.R, fit.t, None, SCALE, "huber")
    return inst, fit.R, fit.t, cov


def _cost(f1, f2, R, t):
    e = S.residuals(f1, f2, R, t)
    return float(S.loss(e * e, SCALE, "huber")[0].sum())


def _profile(f1, f2, R, t, iters=50):
    """min over R of the robust cost at fixed t: plain IRLS Gauss-Newton in numpy."""
    f = _cost(f1, f2, R, t)
    for _ in range(iters):
        e, J = S.residuals_and_jacobian(f1, f2, R, t)
        v = S.loss(e * e, SCALE, "huber")[1]
        step = -np.linalg.solve(J[:, :3].T @ (v[:, None] * J[:, :3]), J[:, :3].T @ (v * e))
        R2 = exp_so3(step) @ R
        f_new = _cost(f1, f2, R2, t)
        if not f_new < f:
            break
        R, f = R2, f_new
    return f


def _model(f1, f2, R, t):
    """The cost's curvature A = J^T diag(psi') J and half gradient g at (R, t)."""
    e, J = S.residuals_and_jacobian(f1, f2, R, t)
    return J.T @ (S.influence_slope(e * e, SCALE, "huber")[:, None] * J), J.T @ (S.loss(e * e, SCALE, "huber")[1] * e)


def _oracle_factors(f1, f2, R, t, cov):
    S5 = C.tangent_covariance(cov, t)
    lam, U = np.linalg.eigh(S5[3:, 3:])
    A, g = _model(f1, f2, R, t)
    Hp = A[3:, 3:] - A[3:, :3] @ np.linalg.solve(A[:3, :3], A[:3, 3:])
    gp = g[3:] - A[3:, :3] @ np.linalg.solve(A[:3, :3], g[:3])
    f0, B, out = _cost(f1, f2, R, t), tangent_basis(t), np.ones(2)
    for j in range(2):
        for sign in (1.0, -1.0):
            d = sign * C.PROBE_SIGMAS * np.sqrt(lam[j]) * U[:, j]
            td = t + B @ d
            rise = _profile(f1, f2, R, td / np.linalg.norm(td)) - f0 - 2 * gp @ d
            out[j] = max(out[j], (d @ Hp @ d) / rise)
    return out


@pytest.mark.parametrize("seed, T", [(0, 0.015), (3, 0.015), (1, 0.05), (2, 1.0)])
def test_widening_factors_match_the_numpy_profile(seed, T):
    inst, R, t, cov = _fitted(seed, T)
    S5 = C.tangent_covariance(cov, t)
    A, g = _model(inst.f1, inst.f2, R, t)
    _, factors = S.widen_direction(inst.f1, inst.f2, R, t, S5, A, g, SCALE, None, "huber", "angular", C.PROBE_SIGMAS,
                                   C.MAX_WIDENING, 30)
    np.testing.assert_allclose(factors, _oracle_factors(inst.f1, inst.f2, R, t, cov), rtol=1e-5)
    _, few = S.widen_direction(inst.f1, inst.f2, R, t, S5, A, g, SCALE, None, "huber", "angular", C.PROBE_SIGMAS,
                               C.MAX_WIDENING, C.PROFILE_STEPS)
    np.testing.assert_allclose(few, factors, rtol=0.01)  # the published setting: PROFILE_STEPS per probe


def test_widening_never_narrows_and_keeps_the_rotation_given_the_direction():
    inst, R, t, cov = _fitted(0, 0.015)
    wide, factors = C.profile_widened(inst.f1, inst.f2, R, t, cov, None, SCALE, "huber")
    assert factors.min() >= 1.0 and factors.max() > 1.3  # flat profile at 1.5 cm: widened
    a, b = C.tangent_covariance(cov, t), C.tangent_covariance(wide, t)
    assert np.linalg.eigvalsh(b[3:, 3:] - a[3:, 3:]).min() >= -1e-12 * np.abs(a).max()
    assert np.linalg.eigvalsh(b - a).min() >= -1e-9 * np.abs(b).max()  # every marginal at least as wide
    Ka, Kb = a[:3, 3:] @ np.linalg.inv(a[3:, 3:]), b[:3, 3:] @ np.linalg.inv(b[3:, 3:])
    np.testing.assert_allclose(Kb, Ka, rtol=1e-9, atol=1e-12 * np.abs(Ka).max())
    np.testing.assert_allclose(b[:3, :3] - Kb @ b[3:, :3], a[:3, :3] - Ka @ a[3:, :3], rtol=1e-7,
                               atol=1e-9 * np.abs(a[:3, :3]).max())
    assert np.array_equal(wide[:3, :3] @ t, cov[:3, :3] @ t) or np.allclose(wide[:3, :3] @ t, cov[:3, :3] @ t,
                                                                             rtol=1e-9)  # scale stays unobservable


def test_well_determined_direction_is_left_nearly_as_it_was():
    factors = [C.profile_widened(i.f1, i.f2, R, t, cov, None, SCALE, "huber")[1].max()
               for i, R, t, cov in (_fitted(s, 1.0) for s in range(6))]
    assert max(factors) < 1.15
    small = [C.profile_widened(i.f1, i.f2, R, t, cov, None, SCALE, "huber")[1].max()
             for i, R, t, cov in (_fitted(s, 0.015) for s in range(6))]
    assert np.median(small) > 1.3


def test_an_undetermined_direction_is_returned_unchanged():
    inst, R, t, cov = _fitted(0, 0.2)
    flat = cov.copy()
    B = tangent_basis(t)
    flat[:3, :3] += C.UNOBSERVABLE_VARIANCE * B @ B.T
    out, factors = C.profile_widened(inst.f1, inst.f2, R, t, flat, None, SCALE, "huber")
    assert out is flat and np.array_equal(factors, np.ones(2))


def test_a_pose_short_of_the_optimum_does_not_read_as_a_flat_profile():
    """Probes from a pose 0.5 sigma off the optimum along the direction (the rotation re-optimized
    there, as a refinement a few iterations short leaves it, with its own covariance): the profile
    rises less on one side and more on the other; without removing the first-order term the
    flatter side would widen the direction's variance 2x here (6x at 1 sigma off)."""
    inst, R, t, cov = _fitted(2, 1.0)
    S5 = C.tangent_covariance(cov, t)
    lam, U = np.linalg.eigh(S5[3:, 3:])
    t_off = t + tangent_basis(t) @ (0.5 * np.sqrt(lam[1]) * U[:, 1])
    t_off /= np.linalg.norm(t_off)
    R_off = R
    for _ in range(20):  # the rotation alone re-optimized at t_off (Gauss-Newton, as _profile)
        e, J = S.residuals_and_jacobian(inst.f1, inst.f2, R_off, t_off)
        v = S.loss(e * e, SCALE, "huber")[1]
        R_off = exp_so3(-np.linalg.solve(J[:, :3].T @ (v[:, None] * J[:, :3]), J[:, :3].T @ (v * e))) @ R_off
    at_optimum = C.profile_widened(inst.f1, inst.f2, R, t, cov, None, SCALE, "huber")[1]
    cov_off = C.sampson_covariance(inst.f1, inst.f2, R_off, t_off, None, SCALE, "huber")
    off = C.profile_widened(inst.f1, inst.f2, R_off, t_off, cov_off, None, SCALE, "huber")[1]
    assert at_optimum.max() < 1.1 and off.max() < 1.25, (at_optimum, off)  # 2.0 without the correction
