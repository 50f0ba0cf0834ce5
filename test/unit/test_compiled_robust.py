"""The robust path's compiled kernels (relpose_ros/compiled/five_point.py, scoring.py, sampson.py,
rotation.py) against their pure-numpy oracle (test/robust_oracle.py) on seeded instances, to 1e-9
relative: 5-point roots, angular Sampson errors, MSAC scores, the support test's permuted inlier
counts, the rotation-only MSAC batch, Sampson residuals / Jacobian / loss / LM, and
the whole LO-MSAC search and robust solve with the oracle swapped in (same samples -> same
hypotheses, scores and result)."""
import numpy as np
import pytest

import robust_oracle as oracle
from relpose_ros.compiled import five_point as compiled_five_point
from relpose_ros.compiled import rotation as compiled_rotation
from relpose_ros.compiled import sampson as compiled_sampson
from relpose_ros.compiled import scoring as compiled_scoring
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.essential import essential
from relpose_ros.geometry.residuals import sampson_angular
from relpose_ros.geometry.so3 import exp_so3
from relpose_ros.local import covariance, refinement, sampson
from relpose_ros.problem import validate_bearings
from relpose_ros.robust import consensus, ransac, support
from relpose_ros.robust.consensus import draw_samples, msac_scores
from relpose_ros.robust.five_point import five_point_batch
from relpose_ros.robust.options import RobustOptions

REL = 1e-9
SETTINGS = [{"sigma_px": 0.0}, {"sigma_px": 1.0, "outlier_ratio": 0.3},
            {"sigma_px": 0.5, "fov_deg": 150.0, "outlier_ratio": 0.5}, {"sigma_px": 2.0, "fov_deg": 30.0}]


def _samples(cfg, seed, k=60, n=80):
    inst = make_instance(seed, n, **cfg)
    idx = draw_samples(np.random.default_rng(seed), n, k, 5)
    return inst.f1[idx], inst.f2[idx]


def _constraint_residual(E):
    """|2 E E^T E - tr(E E^T) E|_max + |det E| of a unit-norm E (0 for an essential matrix)."""
    return np.abs(2 * E @ E.T @ E - np.trace(E @ E.T) * E).max() + abs(np.linalg.det(E))


@pytest.mark.parametrize("cfg", SETTINGS)
def test_five_point_roots_match_oracle(cfg):
    """The same real roots per sample (eigenvalue order may differ), to 1e-9 unless the sample's
    elimination is ill-conditioned: there the two eigensolvers (ours: balancing, Hessenberg, Francis
    QR, then y and z from the action matrix's structure; the oracle: LAPACK dgeev and its
    eigenvectors) round differently, and ours must satisfy the
    essential constraints no worse than the oracle does."""
    close = total = 0
    ours_res, oracle_res = [], []
    for seed in range(3):
        f1, f2 = _samples(cfg, seed)
        Es, valid = five_point_batch(f1, f2)
        Eo, vo = oracle.five_point_batch(f1, f2)
        assert Es.shape == Eo.shape and valid.shape == vo.shape and not Es[~valid].any()
        assert (valid.sum(axis=1) == vo.sum(axis=1)).mean() >= 0.98
        for b in np.flatnonzero((valid.sum(axis=1) == vo.sum(axis=1)) & valid.any(axis=1)):
            ours, theirs = Es[b][valid[b]], Eo[b][vo[b]]
            d = np.abs(ours[:, None] - theirs[None]).max(axis=(2, 3))  # unit-norm roots: absolute = relative
            for i, j in enumerate(d.argmin(axis=1)):
                total += 1
                close += d[i, j] <= REL
                ours_res.append(_constraint_residual(ours[i]))
                oracle_res.append(_constraint_residual(theirs[j]))
    assert total > 500
    if cfg.get("sigma_px", 0.0) > 0:  # noisy samples are well conditioned
        assert close >= 0.95 * total, close / total
    assert np.median(ours_res) <= 2 * np.median(oracle_res) + 1e-15
    assert max(ours_res) <= max(10 * max(oracle_res), 1e-9)


def test_root_yz_matches_the_eigenvector_and_refuses_a_degenerate_system():
    """y, z of each real root from the 6x5 structured system equal the eigenvector's (inverse
    iteration, the fallback) to 1e-7 on noisy samples; an all-zero elimination has no pivot."""
    I11, I21, unit, red = compiled_five_point.TABLES
    f1s, f2s = _samples({"sigma_px": 1.0}, 3)
    checked = 0
    for f1, f2 in zip(f1s, f2s):
        E = compiled_five_point._null_space(np.ascontiguousarray(f1), np.ascontiguousarray(f2))
        A = compiled_five_point._constraints(E, I11, I21)
        Cr, ok = compiled_five_point._lu_solve(np.ascontiguousarray(A[:, :10]), np.ascontiguousarray(A[:, 10:]))
        assert ok
        M = np.zeros((10, 10))
        M[unit[0], unit[1]] = 1.0
        M[red[0], :] = -Cr[red[1], :]
        for lam in np.linalg.eigvals(M):
            if abs(lam.imag) > 1e-9 * max(1.0, abs(lam.real)):
                continue
            yz = np.empty(2)
            assert compiled_five_point._root_yz(Cr, red, lam.real, np.empty((6, 6)), yz)
            v, b = np.empty(10), np.empty(10)
            compiled_five_point._eigenvector(M, lam.real, np.empty((10, 10)), np.empty(10, dtype=np.int64), v, b)
            ref = v[7:9] / v[9]
            assert np.abs(yz - ref).max() <= 1e-7 * max(1.0, np.abs(ref).max()), (yz, ref)
            checked += 1
    assert checked > 100
    assert not compiled_five_point._root_yz(np.zeros((10, 10)), red, 0.0, np.empty((6, 6)), np.empty(2))


def test_five_point_degenerate_samples_have_no_roots():
    f = np.zeros((2, 5, 3))
    f[1] = [0.0, 0.0, 1.0]  # one direction five times: rank-1 system
    Es, valid = five_point_batch(f, f)
    Eo, vo = oracle.five_point_batch(f, f)
    assert not valid[0].any() and not vo[0].any()
    assert np.isfinite(Es).all() and valid.sum() == vo.sum()


@pytest.mark.parametrize("cfg", SETTINGS)
def test_msac_scores_and_sampson_errors_match_oracle(cfg):
    inst = make_instance(7, 300, **cfg)
    Es = np.random.default_rng(0).normal(size=(25, 3, 3))
    Es[:5] = five_point_batch(*_samples(cfg, 7, k=1))[0][0, :5]
    for E in Es[:8]:
        ours, theirs = sampson_angular(inst.f1, inst.f2, E), oracle.sampson_angular(inst.f1, inst.f2, E)
        assert np.abs(ours - theirs).max() <= REL * np.abs(theirs).max()
    for th in (1e-3, 2.5e-3, 1.0):
        ours = msac_scores(inst.f1, inst.f2, Es, th)
        theirs = oracle.msac_scores(inst.f1, inst.f2, Es, th)
        assert np.abs(ours - theirs).max() <= REL * np.abs(theirs).max()


@pytest.mark.parametrize("cfg", SETTINGS)
def test_permuted_inlier_counts_match_oracle(cfg):
    """Counts of each shuffled pairing and of the identity one (the model's own inliers)."""
    inst = make_instance(9, 200, **cfg)
    rng = np.random.default_rng(9)
    perms = np.stack([np.arange(200)] + [rng.permutation(200) for _ in range(4)])
    E = essential(inst.R, inst.t)
    for th in (3e-2, 1e-3, 1e-2):
        ours = compiled_scoring.permuted_inliers(inst.f1, inst.f2, perms, E, th)
        assert np.array_equal(ours, oracle.permuted_inliers(inst.f1, inst.f2, perms, E, th))
        assert ours[0] == np.count_nonzero(sampson_angular(inst.f1, inst.f2, E) <= th)
    assert ours[1:].max() < ours[0]  # at 1e-2 rad the true pairing has the most inliers


@pytest.mark.parametrize("translation", [0.0, 1.0])
def test_rotation_msac_batch_matches_oracle(translation):
    """One rotation-only batch: the same best-sample decision, refit score and consensus as numpy;
    no improvement when the batch cannot beat `best`."""
    inst = make_instance(5, 150, sigma_px=1.0, outlier_ratio=0.2, translation=translation)
    w = np.ones(150)
    idx = draw_samples(np.random.default_rng(5), 150, 40, 2)
    th2 = (1.7 * 7.5e-3) ** 2
    ours = compiled_rotation.msac_batch(inst.f1, inst.f2, w, idx, th2, np.inf)
    theirs = oracle.rotation_msac_batch(inst.f1, inst.f2, w, idx, th2, np.inf)
    assert ours[0] and theirs[0] and np.array_equal(ours[2], theirs[2])
    assert abs(ours[1] - theirs[1]) <= REL * theirs[1]
    if translation == 0.0:
        assert ours[2].sum() >= 0.7 * 150  # pure rotation: the inliers agree with one rotation
    assert compiled_rotation.msac_batch(inst.f1, inst.f2, w, idx, th2, 0.5 * ours[1])[:2] == (False, 0.5 * ours[1])


def _perturbed(seed, n=200, **kw):
    inst = make_instance(seed, n, **kw)
    rng = np.random.default_rng(seed)
    R = exp_so3(rng.normal(scale=0.02, size=3)) @ inst.R
    t = inst.t + rng.normal(scale=0.05, size=3)
    return inst, R, t / np.linalg.norm(t)


@pytest.mark.parametrize("metric", sampson.METRICS)
def test_sampson_residuals_jacobian_loss_match_oracle(metric):
    inst, R, t = _perturbed(3, outlier_ratio=0.3)
    e, J = sampson.residuals_and_jacobian(inst.f1, inst.f2, R, t, metric)
    eo, Jo = oracle.residuals_and_jacobian(inst.f1, inst.f2, R, t, metric)
    assert np.abs(e - eo).max() <= REL * np.abs(eo).max()
    assert np.abs(J - Jo).max() <= REL * np.abs(Jo).max()
    assert np.array_equal(sampson.residuals(inst.f1, inst.f2, R, t, metric), e)
    for kind in sampson.LOSSES:
        s = e * e
        for a, b in zip(sampson.loss(s, 1e-3, kind), oracle.loss(s, 1e-3, kind)):
            assert np.abs(a - b).max() <= REL * max(np.abs(b).max(), 1e-300)
    with pytest.raises(ValueError, match="unknown loss"):
        sampson.loss(s, 1e-3, "l1")


@pytest.mark.parametrize("kind", sampson.LOSSES)
@pytest.mark.parametrize("metric", sampson.METRICS)
def test_sampson_lm_matches_oracle(kind, metric):
    for seed in range(3):
        inst, R, t = _perturbed(10 + seed, outlier_ratio=0.2 * seed)
        w = None if seed == 0 else np.random.default_rng(seed).uniform(0.3, 3.0, len(inst.f1))
        R1, t1, f1, e1, it1 = sampson.refine(inst.f1, inst.f2, R, t, 1.5e-3, w, kind, metric)
        R2, t2, f2, e2, it2 = oracle.refine(inst.f1, inst.f2, R, t, 1.5e-3, w, kind, metric)
        assert it1 == it2 and (it1 > 1 or kind == "truncated")  # truncated: flat beyond c, may stop at once
        assert np.abs(R1 - R2).max() <= REL and np.abs(t1 - t2).max() <= REL
        assert abs(f1 - f2) <= REL * f2
        assert np.abs(e1 - e2).max() <= REL * np.abs(e2).max()


def _use_oracle(monkeypatch):
    """Swap every robust-path kernel for its numpy oracle at the call sites."""
    monkeypatch.setattr(ransac, "five_point_batch", oracle.five_point_batch)
    for module in (ransac, consensus):
        monkeypatch.setattr(module, "sampson_angular", oracle.sampson_angular)
    monkeypatch.setattr(support, "permuted_inliers", oracle.permuted_inliers)
    monkeypatch.setattr(compiled_rotation, "msac_batch", oracle.rotation_msac_batch)
    monkeypatch.setattr(ransac, "msac_scores", oracle.msac_scores)
    monkeypatch.setattr(sampson, "refine", oracle.refine)
    monkeypatch.setattr(sampson, "residuals", oracle.residuals)
    monkeypatch.setattr(refinement, "residuals", oracle.residuals)
    monkeypatch.setattr(covariance, "residuals_and_jacobian", oracle.residuals_and_jacobian)
    monkeypatch.setattr(covariance, "loss", oracle.loss)


@pytest.mark.parametrize("n", [150, 500])  # all roots scored / preview ranking path
def test_lo_msac_search_matches_oracle(n, monkeypatch):
    """Same seeded samples -> the same best hypothesis, errors and sample count."""
    inst = make_instance(21, n, sigma_px=1.0, outlier_ratio=0.3)
    p = validate_bearings(inst.f1, inst.f2, None)
    opt = RobustOptions(threshold=1.0 / 800.0)
    E1, e1, it1 = ransac.ransac_essential(p, opt, np.random.default_rng(4))
    _use_oracle(monkeypatch)
    E2, e2, it2 = ransac.ransac_essential(p, opt, np.random.default_rng(4))
    assert it1 == it2 and it1 > opt.min_iterations
    assert min(np.abs(E1 - E2).max(), np.abs(E1 + E2).max()) <= REL * np.abs(E2).max()
    assert np.abs(e1 - e2).max() <= REL * np.abs(e2).max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_robust_solve_matches_oracle(seed, monkeypatch):
    """solve_relative_pose(robust="ransac", focal_px) with the kernels and with the oracle: the
    same consensus, certified optimum, bound and refined pose."""
    inst = make_instance(seed, 500, sigma_px=1.0, fov_deg=60, translation=0.5, min_depth=1, max_depth=4,
                         outlier_ratio=0.3)
    a = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0)
    _use_oracle(monkeypatch)
    b = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0)
    assert a.status == b.status == "certified" and a.refined and b.refined
    assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.inliers_certified, b.inliers_certified)
    for x, y in ((a.R, b.R), (a.t, b.t), (a.R_certified, b.R_certified), (a.t_certified, b.t_certified)):
        assert np.abs(x - y).max() <= REL
    assert abs(a.cost - b.cost) <= REL * b.cost and abs(a.lower_bound - b.lower_bound) <= REL * abs(b.lower_bound)
    assert abs(a.geometric_cost - b.geometric_cost) <= REL * b.geometric_cost


@pytest.mark.parametrize("module,name", [(compiled_five_point, "five_point_batch"),
                                         (compiled_scoring, "msac_scores"), (compiled_sampson, "refine"),
                                         (compiled_scoring, "permuted_inliers"), (compiled_rotation, "msac_batch")])
def test_robust_kernels_are_nogil_and_cached(module, name):
    disp = getattr(module, name)
    assert disp.targetoptions.get("nogil")
    assert disp._cache.cache_path, "cache=True: compiled code is stored on disk"
