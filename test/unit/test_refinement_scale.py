"""local/refinement.py: the noise scale that sets the refinement's loss scale and support window."""
from __future__ import annotations

import numpy as np

from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.refinement import LOSS_FACTOR, SUPPORT_FACTOR, noise_scale, refine_certified
from relpose_ros.local.sampson import residuals


def test_noise_scale_is_the_clipped_mad():
    rng = np.random.default_rng(0)
    e = np.abs(rng.normal(scale=0.5, size=20000))
    assert abs(noise_scale(e, 1.0) - 0.5) < 0.02  # 1.4826 median |e| of N(0, 0.5^2)
    assert noise_scale(e, 0.3) == 0.3  # never above the threshold
    assert noise_scale(np.zeros(10), 1.0) == 1.0 / SUPPORT_FACTOR  # never below threshold / 3
    assert noise_scale(np.array([]), 0.7) == 0.7


def _window(threshold_px, adaptive, seed):
    f = 1500.0
    inst = make_instance(seed, num_points=200, sigma_px=1.0, fov_deg=20, translation=0.2, max_depth=4,
                         outlier_ratio=0.3, focal_px=f)
    ref = refine_certified(inst.f1, inst.f2, inst.R, inst.t, threshold_px / f, noise_adaptive=adaptive)
    return inst, ref, f


def test_a_three_sigma_threshold_keeps_a_three_sigma_window():
    """At 3 px with 1 px noise the window is ~3 px (the noise's 3 sigma), not 9 px: fewer outliers in it."""
    n_adapt, n_fixed = 0, 0
    for seed in range(5):
        inst, ref, f = _window(3.0, True, seed)
        e = np.abs(residuals(inst.f1, inst.f2, ref.R, ref.t)) * f
        assert 1.0 <= ref.scale * f / LOSS_FACTOR < 1.3  # noise scale ~1 px (>= threshold / 3), not 3 px
        assert e[ref.support].max() <= 3.0 * 1.3 + 1e-9 and ref.support[~inst.outliers].mean() > 0.9
        n_adapt += int(ref.support[inst.outliers].sum())
        n_fixed += int(_window(3.0, False, seed)[1].support[inst.outliers].sum())
        assert np.array_equal(ref.inliers, e <= 3.0)  # reported inliers: the user's threshold
    assert n_adapt < n_fixed


def test_a_noise_level_threshold_keeps_its_window():
    """At 1 px (the noise level) the scale is clipped to the threshold's neighbourhood: window ~3 px."""
    for seed in range(3):
        inst, ref, f = _window(1.0, True, seed)
        assert 0.6 < ref.scale * f / LOSS_FACTOR <= 1.0
        assert ref.support[~inst.outliers].mean() > 0.9
