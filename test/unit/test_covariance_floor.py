"""The published covariance's pooled floor (local/covariance.py sampson_covariance(pooled_floor=True),
loewner_max): never narrower than the sandwich nor than its pooled form, and equal to the sandwich
where that already covers the pooled form."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.data.synthetic import make_instance
from relpose_ros.local import covariance as C
from relpose_ros.local import sampson as S

FOCAL = 1500.0
SCALE = 2.0 / FOCAL


def _psd(rng, n: int, rank: int | None = None) -> np.ndarray:
    A = rng.normal(size=(n, rank or n))
    return A @ A.T


def _min_eig(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())


@pytest.mark.parametrize("seed", range(5))
def test_loewner_max_is_above_both(seed):
    rng = np.random.default_rng(seed)
    X, Y = _psd(rng, 5, rank=3), _psd(rng, 5)
    Z = C.loewner_max(X, Y)
    scale = np.abs(Z).max()
    assert _min_eig(Z - X) >= -1e-10 * scale and _min_eig(Z - Y) >= -1e-10 * scale
    assert np.allclose(Z, Z.T)


def test_loewner_max_keeps_the_larger_one():
    rng = np.random.default_rng(7)
    Y = _psd(rng, 5)
    X = Y + _psd(rng, 5, rank=2)  # X >= Y: nothing to raise
    assert np.allclose(C.loewner_max(X, Y), X, rtol=1e-10, atol=1e-12 * np.abs(X).max())
    small = 0.5 * Y  # Y >= it: the result is Y
    assert np.allclose(C.loewner_max(small, Y), Y, rtol=1e-10, atol=1e-12 * np.abs(Y).max())


def _narrow_fov_fit(seed: int):
    inst = make_instance(seed, num_points=100, sigma_px=1.0, fov_deg=20.0, translation=0.2, min_depth=1.0,
                         max_depth=4.0, focal_px=FOCAL)
    fit = S.refine_best(inst.f1, inst.f2, [(inst.R, inst.t)], SCALE, None, "huber", "angular", 100)
    return inst, fit.R, fit.t


def test_floored_sandwich_covers_the_sandwich_and_the_pooled_form():
    """On narrow-FOV fits: the floored covariance is above the plain sandwich and above phi A^-1
    (recomputed here from the definitions), and on some instance strictly above the sandwich."""
    raised = 0
    for seed in range(6):
        inst, R, t = _narrow_fov_fit(seed)
        plain = C.tangent_covariance(C.sampson_covariance(inst.f1, inst.f2, R, t, None, SCALE, "huber"), t)
        floored = C.tangent_covariance(C.sampson_covariance(inst.f1, inst.f2, R, t, None, SCALE, "huber",
                                                            pooled_floor=True), t)
        e, J = S.residuals_and_jacobian(inst.f1, inst.f2, R, t)
        slope = S.influence_slope(e * e, SCALE, "huber")
        A = J.T @ (slope[:, None] * J)
        psi = S.loss(e * e, SCALE, "huber")[1] * e
        h = np.clip(slope * np.einsum("ij,jk,ik->i", J, np.linalg.pinv(A), J), 0.0, C.MAX_LEVERAGE)
        pooled = float(np.sum(psi * psi / (1.0 - h) ** 2) / slope.sum()) * np.linalg.inv(A)
        scale = np.abs(floored).max()
        assert _min_eig(floored - plain) >= -1e-7 * scale  # roundoff of the eigen-decompositions
        assert _min_eig(floored - pooled) >= -1e-7 * scale
        raised += _min_eig(plain - pooled) < -1e-3 * np.abs(pooled).max()
    assert raised >= 1


def test_floor_is_invariant_to_the_weights_scale_and_ignores_zero_weights():
    """Weights are relative inverse variances: scaling them all changes nothing, and a pair of weight
    zero counts as absent (the floor's phi = sum (w psi)^2 / sum w psi' and A scale alike)."""
    inst, R, t = _narrow_fov_fit(1)
    w = np.random.default_rng(3).uniform(0.5, 2.0, len(inst.f1))

    def cov(f1, f2, weights):
        return C.sampson_covariance(f1, f2, R, t, weights, SCALE, "huber", pooled_floor=True)

    base = cov(inst.f1, inst.f2, w)
    assert np.allclose(cov(inst.f1, inst.f2, 10.0 * w), base, rtol=1e-9, atol=0.0)
    w0 = w.copy()
    w0[:7] = 0.0
    assert np.allclose(cov(inst.f1, inst.f2, w0), cov(inst.f1[7:], inst.f2[7:], w[7:]), rtol=1e-9, atol=0.0)


def test_second_basin_test_gets_the_sandwich_and_the_widening_the_floored_one(monkeypatch):
    """The floor changes the published covariance only: the second-basin test (labels) still reads
    the plain sandwich, the profile widening starts from the floored one."""
    from relpose_ros import core
    from relpose_ros.core import solve_relative_pose

    seen = {}
    second, widened = core._second_basin, core._widened

    def spy_second(problem, ref, cov, w, minima):
        seen["second"] = (cov, core._covariances(problem, ref, w, True)[0])
        return second(problem, ref, cov, w, minima)

    def spy_widened(problem, ref, w, robust, cov):
        seen["widened"] = (cov, core._covariances(problem, ref, w, robust)[1])
        return widened(problem, ref, w, robust, cov)

    monkeypatch.setattr(core, "_second_basin", spy_second)
    monkeypatch.setattr(core, "_widened", spy_widened)
    differ = 0
    for seed in range(4):
        inst, _, _ = _narrow_fov_fit(seed)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=FOCAL, threshold_px=1.0)
        assert res.refined and set(seen) == {"second", "widened"}
        (given, plain), (start, floored) = seen["second"], seen["widened"]
        assert np.array_equal(given, plain) and np.array_equal(start, floored)
        differ += not np.allclose(plain, floored, rtol=1e-6, atol=0.0)
        seen.clear()
    assert differ >= 1
