"""Fast certifiable path (issue 5): soundness, agreement with the seed's SDP, verification."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from relpose_ros import essential_form as ef
from relpose_ros import fast
from relpose_ros.certificate import is_certified
from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.geometry import rotation_angle_deg
from relpose_ros.problem_data import data_matrix, validate_bearings
from relpose_ros.seed_pipeline import solve_seed_sdp
from relpose_ros.synthetic import make_instance


def _sdp_optimum(inst):
    """Certified optimum of the seed's relaxation (bypassing degeneracy relabelling)."""
    out = solve_seed_sdp(data_matrix(validate_bearings(inst.f1, inst.f2)))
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
    CE = ef.essential_data_matrix(p.f1, p.f2, p.weights)
    from relpose_ros.problem_data import cost

    assert fast.essential_cost(CE, inst.R, inst.t) == pytest.approx(cost(data_matrix(p), inst.R, inst.t),
                                                                     rel=1e-10)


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
        CE = ef.essential_data_matrix(p.f1, p.f2, p.weights)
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

    monkeypatch.setattr(core, "solve_fast", refuse)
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
        if not res.info.get("optimum_certified"):
            return dataclasses.replace(res, status="pure_rotation", certified=False)
        return res

    real_fast = fast.solve_fast
    monkeypatch.setattr(core, "solve_fast", lambda *a, **k: dataclasses.replace(real_fast(*a, **k), lower_bound=-1.0))
    monkeypatch.setattr(core, "_result", flag_uncertified)
    res = solve_relative_pose(inst.f1, inst.f2, method="auto")
    assert res.method == "sdp" and res.certified
