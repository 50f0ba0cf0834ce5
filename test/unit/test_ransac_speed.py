"""The batched pieces of the LO-MSAC loop (relpose_ros.robust.ransac): the compiled 5-point solver,
MSAC scoring, sampling and 2-point Kabsch agree with their per-sample references. Seeded; no timing."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.core import solve_relative_pose
from relpose_ros.geometry.so3 import kabsch, project_so3_batch, rotation_angle_deg
from relpose_ros.robust.five_point import five_point, five_point_batch
from relpose_ros.robust.consensus import PREVIEW, draw_samples, msac_scores
from relpose_ros.robust.options import RobustOptions
from relpose_ros.data.synthetic import make_instance
from oracles import sampson_many


def _essential_defect(E):
    s = np.linalg.svd(E, compute_uv=False)
    return max((s[0] - s[1]) / s[0], s[2] / s[0])


def _samples(seed, k, n=30, **kw):
    inst = make_instance(seed, n, **kw)
    idx = draw_samples(np.random.default_rng(seed), n, k, 5)
    return inst, idx


def test_five_point_batch_exact_on_noise_free_data():
    inst, idx = _samples(3, 25, sigma_px=0.0)
    Es, valid = five_point_batch(inst.f1[idx], inst.f2[idx])
    assert Es.shape == (25, 10, 3, 3) and valid.shape == (25, 10)
    assert valid.any(axis=1).all() and (valid.sum(axis=1) % 2 == 0).all()  # real roots come in even counts
    for b in range(25):
        roots = Es[b][valid[b]]
        assert np.allclose(np.linalg.norm(roots, axis=(1, 2)), 1.0)
        assert sampson_many(inst.f1[idx[b]], inst.f2[idx[b]], roots).max() < 1e-9  # every root fits its sample
        assert max(_essential_defect(E) for E in roots) < 1e-6
        assert sampson_many(inst.f1, inst.f2, roots).max(axis=1).min() < 1e-8  # one root is the true E


def test_five_point_batch_finds_opencv_roots_on_noisy_samples():
    missed, total = 0, 0
    for seed in range(40):
        inst, idx = _samples(100 + seed, 3, n=40, sigma_px=0.5)
        Es, valid = five_point_batch(inst.f1[idx], inst.f2[idx])
        for b in range(3):
            ours = Es[b][valid[b]]
            for E in five_point(inst.f1[idx[b]], inst.f2[idx[b]]):
                E = E / np.linalg.norm(E)
                if _essential_defect(E) > 1e-6:  # OpenCV occasionally returns a non-essential root
                    continue
                total += 1
                d = min(min(np.linalg.norm(E - F), np.linalg.norm(E + F)) for F in ours) if len(ours) else 9
                missed += d > 1e-3
    assert total > 300 and missed <= total // 100


def test_five_point_batch_any_bearing_direction_and_degenerate_member():
    inst = make_instance(4, 20, sigma_px=0.0)
    Q = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # all f_z < 0 now
    f1, f2 = inst.f1 @ Q.T, inst.f2 @ Q.T
    s1 = np.stack([f1[:5], f1[5:10], np.repeat(f1[:1], 5, axis=0)])  # third sample: one point 5 times
    s2 = np.stack([f2[:5], f2[5:10], np.repeat(f2[:1], 5, axis=0)])
    s1, s2 = np.concatenate([s1, np.zeros((1, 5, 3))]), np.concatenate([s2, np.zeros((1, 5, 3))])
    Es, valid = five_point_batch(s1, s2)  # must not raise for the degenerate members
    assert np.isfinite(Es).all() and not valid[3].any()  # singular elimination: no roots, batch kept
    for b in range(2):
        assert sampson_many(f1, f2, Es[b][valid[b]]).max(axis=1).min() < 1e-8


@pytest.mark.parametrize("n", [5, 7, 40, 64, 65, 300])
def test_draw_samples_rows_are_distinct_indices(n):
    idx = draw_samples(np.random.default_rng(n), n, 200, 5)
    assert idx.shape == (200, 5) and idx.min() >= 0 and idx.max() < n
    assert all(len(set(row)) == 5 for row in idx.tolist())
    if n >= 40:  # all pairs get drawn
        assert len(np.unique(idx)) > 0.9 * n


def test_msac_scores_match_sampson_many():
    inst = make_instance(8, 60, outlier_ratio=0.3)
    Es = np.random.default_rng(0).normal(size=(7, 3, 3))
    for th in (1e-3, 0.05, 10.0):  # mostly truncated / mixed / nothing truncated
        ref = np.minimum(sampson_many(inst.f1, inst.f2, Es) ** 2, th * th).sum(axis=1)
        assert np.allclose(msac_scores(inst.f1, inst.f2, Es, th), ref, rtol=1e-8, atol=1e-14)


def test_kabsch_batch_matches_kabsch():
    inst = make_instance(9, 40, outlier_ratio=0.5)
    idx = draw_samples(np.random.default_rng(1), 40, 30, 2)
    H = np.einsum("bki,bkj->bij", inst.f1[idx], inst.f2[idx])
    Rs = project_so3_batch(H)
    for b in range(30):
        R = kabsch(inst.f1[idx[b]], inst.f2[idx[b]], np.ones(2))
        assert np.allclose(Rs[b], R, atol=1e-9)
        assert np.isclose(np.linalg.det(Rs[b]), 1.0)


def test_outlier_free_ransac_draws_min_iterations():
    inst = make_instance(12, 100)
    res = solve_relative_pose(inst.f1, inst.f2, method="8pt+eig", robust="ransac")
    assert res.info["ransac_iterations"] == RobustOptions().min_iterations
    assert res.inliers.mean() > 0.97 and rotation_angle_deg(res.R, inst.R) < 0.2


def test_ransac_with_preview_and_outliers():
    n = 4 * PREVIEW + 100  # the preview ranking path
    inst = make_instance(13, n, outlier_ratio=0.5)
    res = solve_relative_pose(inst.f1, inst.f2, "8pt+eig", robust="ransac", robust_options=RobustOptions(seed=3))
    inl = ~inst.outliers
    assert np.sum(res.inliers & inl) / inl.sum() > 0.95 and np.sum(res.inliers & ~inl) <= 0.02 * n
    assert rotation_angle_deg(res.R, inst.R) < 0.2
    assert res.info["ransac_iterations"] >= 100  # the adaptive count at w = 0.5 is ~220
