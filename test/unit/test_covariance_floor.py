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


def test_least_squares_covariance_has_no_floor_to_apply():
    """Without a robust loss the covariance is sigma^2 (J^T J)^-1, the pooled form itself."""
    inst, R, t = _narrow_fov_fit(0)
    a = C.sampson_covariance(inst.f1, inst.f2, R, t, None, None, "squared")
    b = C.sampson_covariance(inst.f1, inst.f2, R, t, None, None, "squared", pooled_floor=True)
    assert np.array_equal(a, b)
