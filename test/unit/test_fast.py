"""Fast certifiable path: soundness, agreement with the seed's SDP, verification."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from relpose_ros.certificate.essential16 import form as ef
from relpose_ros.certificate.essential16 import pipeline as fast
from relpose_ros.certificate.bound import is_certified
from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.certificate.shor40.lifting import data_matrix
from relpose_ros.certificate.shor40.pipeline import solve_seed_sdp
from relpose_ros.problem import essential_cost, validate_bearings
from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.linear import linear_start
from oracles import seed_form_cost


def _sdp_optimum(inst):
    """Certified optimum of the seed's relaxation (bypassing degeneracy relabelling)."""
    problem = validate_bearings(inst.f1, inst.f2)
    out = solve_seed_sdp(data_matrix(problem), problem.essential_data)
    assert is_certified(out.cost, out.lower_bound, 1e-9, 1e-6)
    return out


def test_essential_constraints_vanish_on_feasible_points():
    rng = np.random.default_rng(3)
    for k in range(5):
        R = Rotation.random(random_state=k).as_matrix()
        t = rng.normal(size=3)
        t /= np.linalg.norm(t)
        z = ef.lift(R, t)
        assert z @ z == pytest.approx(ef.NORM_SQ, abs=1e-12)
        assert max(abs(z @ A @ z) for A in ef.constraints()) < 1e-12


def test_essential_objective_equals_seed_cost():
    inst = make_instance(seed=4, num_points=30)
    p = validate_bearings(inst.f1, inst.f2)
    assert essential_cost(p.essential_data, inst.R, inst.t) == pytest.approx(
        seed_form_cost(data_matrix(p), inst.R, inst.t), rel=1e-10)


@pytest.mark.parametrize("seed", range(12))
def test_fast_agrees_with_sdp_optimum(seed):
    inst = make_instance(seed=seed)
    ref = _sdp_optimum(inst)
    res = solve_relative_pose(inst.f1, inst.f2, method="fast")
    if res.certified:
        assert res.cost <= ref.cost + max(1e-9, 1e-6 * ref.cost)
        assert min(rotation_angle_deg(R, res.R) for R, _ in res.candidates) < 1e-3 or \
            min(rotation_angle_deg(ref.R, R) for R, _ in res.candidates) < 1e-3
    assert verify_certificate(inst.f1, inst.f2, res) == pytest.approx(res.lower_bound, abs=1e-12)


def test_wrong_local_minimum_is_never_certified():
    """Local minima reached from far rotation starts: whenever their cost is above the certified
    optimum, the fast certificate must refuse them."""
    wrong_seen = 0
    for seed in range(12):
        inst = make_instance(seed=seed, sigma_px=2.0, num_points=8, fov_deg=60)
        ref = _sdp_optimum(inst)
        p = validate_bearings(inst.f1, inst.f2)
        CE = p.essential_data
        for k in range(6):
            R0 = Rotation.random(random_state=100 + k).as_matrix() @ ref.R
            out = fast.solve_fast(CE, starts=[(R0, ref.t)])
            if out.cost > ref.cost + max(1e-9, 1e-6 * ref.cost) * 10:
                wrong_seen += 1
                assert not is_certified(out.cost, out.lower_bound, 1e-9, 1e-6)
            assert out.lower_bound <= ref.cost + 1e-12  # a bound never exceeds the optimum
    assert wrong_seen > 0  # the test did exercise wrong minima


def test_tampered_multipliers_break_the_certificate():
    inst = make_instance(seed=2, num_points=50)
    res = solve_relative_pose(inst.f1, inst.f2, method="fast")
    assert res.certified
    lam = np.array(res.certificate.multipliers, float)
    lam[np.argmax(np.abs(lam))] *= 1.5
    bad = dataclasses.replace(res, certificate=dataclasses.replace(res.certificate, multipliers=lam))
    assert verify_certificate(inst.f1, inst.f2, bad) < res.lower_bound - 1e-12


def test_auto_falls_back_to_sdp_when_fast_cannot_certify(monkeypatch):
    inst = make_instance(seed=5)
    real = fast.solve_fast

    def refuse(*a, **k):  # keep the estimate, destroy the bound
        out = real(*a, **k)
        return dataclasses.replace(out, lower_bound=-1.0)

    import relpose_ros.core as core

    real_fused = core.solve_fast_fused

    def refuse_fused(*a, **k):  # the first start of the one-kernel path: the same
        fs = real_fused(*a, **k)
        assert fs.out is not None
        return fs._replace(out=dataclasses.replace(fs.out, lower_bound=-1.0))

    monkeypatch.setattr(core, "solve_fast", refuse)
    monkeypatch.setattr(core, "solve_fast_fused", refuse_fused)
    res = solve_relative_pose(inst.f1, inst.f2, method="auto")
    assert res.method == "sdp" and res.certified
    assert verify_certificate(inst.f1, inst.f2, res) == pytest.approx(res.lower_bound, abs=1e-12)


@pytest.mark.parametrize("method", ["fast", "auto"])
def test_bad_input_like_sdp(method):
    f = np.random.default_rng(0).normal(size=(10, 3))
    with pytest.raises(ValueError):
        solve_relative_pose(f, f[:9], method=method)
    g = f.copy()
    g[3] = np.nan
    with pytest.raises(ValueError):
        solve_relative_pose(f, g, method=method)
    g = f.copy()
    g[2] = 0.0
    with pytest.raises(ValueError):
        solve_relative_pose(g, f, method=method)
    assert solve_relative_pose(f[:5], f[:5], method=method).status == "insufficient_data"


@pytest.mark.parametrize("num_points", [10, 50])
def test_noise_free_data_certified_and_exact(num_points):
    """Zero residual: the first certifying multipliers are ~0; the strict search must still certify."""
    for seed in range(3):
        inst = make_instance(seed=seed, num_points=num_points, sigma_px=0.0, max_t=2.0, translation=1.0)
        res = solve_relative_pose(inst.f1, inst.f2, method="fast")
        assert res.status == "certified", res.info
        assert np.linalg.norm(res.R - inst.R) < 1e-8  # chordal: arccos cannot resolve 1e-6 deg
        assert np.linalg.norm(res.t - inst.t) < 1e-8


def test_auto_does_not_stop_at_a_flagged_local_minimum(monkeypatch):
    """A degenerate label on an uncertified local minimum is not final for auto."""
    import relpose_ros.core as core

    inst = make_instance(seed=3)
    real = core._result

    def flag_uncertified(*a, **k):
        res = real(*a, **k)
        if not res.optimum_certified:
            return dataclasses.replace(res, status="pure_rotation", certified=False)
        return res

    real_fast = fast.solve_fast
    monkeypatch.setattr(core, "solve_fast", lambda *a, **k: dataclasses.replace(real_fast(*a, **k), lower_bound=-1.0))
    monkeypatch.setattr(core, "_result", flag_uncertified)
    real_fused = core.solve_fast_fused  # its first start is handed to the Python path (patched above)
    monkeypatch.setattr(core, "solve_fast_fused", lambda *a, **k: real_fused(*a, **k)._replace(out=None))
    res = solve_relative_pose(inst.f1, inst.f2, method="auto")
    assert res.method == "sdp" and res.certified


def test_canonical_frame_maps_the_canonical_point_and_the_constraint_span():
    """canonical.py: (U, V) = frame(R, t) has U e3 = t, U V^T = R; the congruence G . G^T maps every
    constraint of the 16-variable form into their span (what fast_certificate relies on)."""
    from relpose_ros.geometry import canonical

    rng = np.random.default_rng(4)
    A = ef.constraints()
    coef = np.linalg.pinv(A.reshape(A.shape[0], -1).T)
    for R in Rotation.random(5, random_state=3).as_matrix():
        t = rng.normal(size=3)
        t /= np.linalg.norm(t)
        U, V = canonical.frame(R, t)
        assert np.allclose(U @ V.T, R, atol=1e-14) and np.allclose(U[:, 2], t, atol=1e-15)
        assert np.linalg.det(U) == pytest.approx(1.0) and np.linalg.det(V) == pytest.approx(1.0)
        # the lift of (R, t) is G times the lift of (I, e3)
        z_c = ef.lift(np.eye(3), np.array([0.0, 0.0, 1.0]))
        assert np.allclose(canonical.act(np.outer(z_c, z_c), U, V), np.outer(ef.lift(R, t), ef.lift(R, t)),
                           atol=1e-13)
        for k in range(A.shape[0]):
            M = canonical.act(A[k], U, V)
            back = np.tensordot(coef @ M.reshape(-1), A, 1)
            assert np.abs(back - M).max() < 1e-12
    # a matrix outside the span is not reproduced (the check above can fail)
    X = np.zeros((16, 16))
    X[0, 1] = X[1, 0] = 1.0
    assert np.abs(np.tensordot(coef @ X.reshape(-1), A, 1) - X).max() > 0.1


def test_lm_converges_to_a_stationary_point_of_the_essential_cost():
    """refine_lm_essential (canonical-frame Newton/LM): the Riemannian gradient vanishes at its output
    and the cost is no higher than the start's; checked by finite differences on SO(3) x S^2."""
    from relpose_ros.geometry.so3 import exp_so3
    from relpose_ros.local.lm import refine_lm_essential

    for seed in range(5):
        inst = make_instance(seed=seed, num_points=30, sigma_px=1.0)
        p = validate_bearings(inst.f1, inst.f2)
        CE = p.essential_data / np.trace(p.essential_data)
        R0, t0 = linear_start(CE)
        R, t, _ = refine_lm_essential(CE, R0, t0)
        f = essential_cost(CE, R, t)
        assert f <= essential_cost(CE, R0, t0) + 1e-18
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-13) and np.linalg.norm(t) == pytest.approx(1.0)
        h = 1e-6
        for k in range(3):
            w = np.zeros(3)
            w[k] = h
            d = (essential_cost(CE, R @ exp_so3(w), t) - essential_cost(CE, R @ exp_so3(-w), t)) / (2 * h)
            assert abs(d) < 1e-9
        for b in np.linalg.svd(t[None, :])[2][1:]:  # tangent directions of S^2 at t
            tp, tm = t + h * b, t - h * b
            fp, fm = essential_cost(CE, R, tp / np.linalg.norm(tp)), essential_cost(CE, R, tm / np.linalg.norm(tm))
            d = (fp - fm) / (2 * h)
            assert abs(d) < 1e-9


def test_start_off_the_manifold_is_projected_before_certifying():
    """A start slightly off SO(3) x S^2 must not yield an infeasible point below the optimum that is
    labelled certified (review finding: the canonical frame assumed an orthonormal start)."""
    inst = make_instance(seed=2, num_points=30)
    CE = validate_bearings(inst.f1, inst.f2).essential_data
    ref = fast.solve_fast(CE)
    for R0, t0 in [((1 - 1e-7) * inst.R, inst.t), (inst.R, (1 - 1e-7) * inst.t)]:
        out = fast.solve_fast(CE, starts=[(R0, t0)])
        assert np.abs(out.R.T @ out.R - np.eye(3)).max() < 1e-12 and abs(np.linalg.norm(out.t) - 1) < 1e-12
        assert out.cost >= ref.lower_bound


@pytest.mark.parametrize("w", [1e307, 1e120, 1e-320, 1e-200])
def test_weights_outside_the_numeric_range_are_rejected(w):
    """Huge weights overflow the data matrices; subnormal ones underflowed the noise floor
    (ZeroDivisionError) and the SDP's scaling: a clear ValueError instead."""
    inst = make_instance(seed=0, num_points=30)
    weights = np.ones(30)
    weights[3] = w
    with pytest.raises(ValueError, match="positive weights must lie in"):
        solve_relative_pose(inst.f1, inst.f2, method="fast", weights=weights)


@pytest.mark.parametrize("method", ["fast", "sdp"])
def test_certificate_and_labels_do_not_depend_on_the_weight_unit(method):
    """Rescaling all weights rescales cost, bound and tolerance alike (abs_tol is per unit weight,
    the degeneracy noise floor too): same pose, same status, bound scaled by the same factor."""
    inst = make_instance(seed=4, num_points=20)
    ref = solve_relative_pose(inst.f1, inst.f2, method=method)
    assert ref.certified
    for k in (1e-20, 1e8):
        res = solve_relative_pose(inst.f1, inst.f2, method=method, weights=np.full(20, k))
        assert res.status == ref.status and res.certified
        assert rotation_angle_deg(res.R, ref.R) < 1e-5  # the minimizer is fixed to ~sqrt(eps) only
        assert res.lower_bound == pytest.approx(k * ref.lower_bound, rel=1e-5)
        assert verify_certificate(inst.f1, inst.f2, res) == pytest.approx(res.lower_bound, rel=1e-7)
