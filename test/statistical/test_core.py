"""Tests of the certified core: constraints, objective, SDP + recovery + certificate,
baselines, bad input and solver failure. Deterministic (all randomness is seeded).

The 100-instance statistical tests (seed default configuration: 100 SDP solves, then 20 eigensolver
starts per instance) cost ~60-90 s on a 2-core machine with OPENBLAS_NUM_THREADS=1 (several minutes
when the machine is oversubscribed and OpenBLAS spins 2 threads); everything else takes ~10 s.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import relpose_ros.certificate.shor40.sdp as sdp_mod
import relpose_ros.certificate.shor40.pipeline as pipeline_mod
from relpose_ros.certificate.bound import is_certified, lower_bound
from relpose_ros.certificate.shor40.multipliers import certificate_matrix
from relpose_ros.certificate.shor40.constraints import all_constraints, independent_constraints
from relpose_ros.core import DEFAULT_ABS_TOL, DEFAULT_REL_TOL, solve_relative_pose, verify_certificate
from relpose_ros.geometry.cheirality import cheirality_count
from relpose_ros.local.eigensolver import eigensolver
from relpose_ros.certificate.shor40.lifting import N_Z, NORM_SQ, data_matrix, lift, objective_matrix
from relpose_ros.problem import epipolar_cost as cost_direct, validate_bearings
from relpose_ros.result import STATUSES
from relpose_ros.certificate.shor40.sdp import SdpSolution
from relpose_ros.data.synthetic import make_instance
from oracles import seed_form_cost

NUM_STAT_INSTANCES = 100
NUM_EIG_STARTS = 20


# ---------------------------------------------------------------------------------- helpers
def random_rotations(n: int, seed: int) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_matrix().reshape(n, 3, 3)


def random_unit(rng, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def rot_err_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle via the chord |Ra - Rb|_F = 2 sqrt(2) sin(theta / 2): accurate near 0
    (arccos of the trace loses ~1e-6 deg to rounding, which is the tolerance tested here)."""
    return float(np.degrees(2.0 * np.arcsin(min(1.0, np.linalg.norm(Ra - Rb) / (2.0 * np.sqrt(2.0))))))


def dir_err_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between unit vectors via the chord (sign matters)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    return float(np.degrees(2.0 * np.arcsin(min(1.0, np.linalg.norm(a - b) / 2.0))))


def tolerance(c: float) -> float:
    return max(DEFAULT_ABS_TOL, DEFAULT_REL_TOL * abs(c))


def problem_of(inst, weights=None):
    problem = validate_bearings(inst.f1, inst.f2, weights)
    return problem, data_matrix(problem)


# ---------------------------------------------------------------------------------- constraints
def feasible_points(n: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    Rs = random_rotations(n, seed)
    ts = random_unit(rng, n)
    return [(R, t) for R, t in zip(Rs, ts)]


def test_constraint_counts_and_independence():
    allc = all_constraints()
    ind = independent_constraints()
    assert len(allc) == 535  # 55 sphere + 10 x 21 rotation forms (20 independent) + 270 minors
    assert ind.shape == (505, N_Z, N_Z)
    iu = np.triu_indices(N_Z)
    assert np.linalg.matrix_rank(np.stack([m[iu] for m in allc], axis=1)) == 505
    assert np.linalg.matrix_rank(ind[:, iu[0], iu[1]].T) == 505
    for m in list(allc) + list(ind):
        assert np.array_equal(m, m.T)
        assert np.abs(m).max() > 0


@pytest.mark.parametrize("family", ["all", "independent"])
def test_constraints_vanish_on_feasible_points(family):
    mats = np.stack(all_constraints()) if family == "all" else independent_constraints()
    for R, t in feasible_points():
        z = lift(R, t)
        assert z[0] == 1.0
        assert np.isclose(z @ z, 8.0, rtol=0, atol=1e-12)  # |z~|^2 = (1 + |t|^2)(1 + |r|^2) = 8
        vals = np.einsum("i,kij,j->k", z, mats, z)
        assert np.abs(vals).max() < 1e-12


def test_constraints_reject_infeasible_points():
    """Not vacuous: a reflection (det -1), a non-orthogonal matrix and a non-unit t each violate some."""
    mats = independent_constraints()
    R, t = feasible_points(1, seed=3)[0]
    for Rb, tb in ((-R, t), (R @ np.diag([1.0, 1.0, -1.0]), t), (1.1 * R, t), (R, 2.0 * t)):
        z = lift(Rb, tb)
        assert np.abs(np.einsum("i,kij,j->k", z, mats, z)).max() > 1e-3


# ---------------------------------------------------------------------------------- objective
@pytest.mark.parametrize("seed", range(5))
def test_objective_matrix_reproduces_cost(seed):
    rng = np.random.default_rng(100 + seed)
    n = 5 + 10 * seed
    f1, f2 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))  # not unit: validation normalizes
    w = rng.uniform(0.1, 2.0, n)
    problem = validate_bearings(f1, f2, w)
    C = data_matrix(problem)
    Q0 = objective_matrix(C)
    assert C.shape == (27, 27) and Q0.shape == (N_Z, N_Z)
    assert np.allclose(C, C.T, rtol=0, atol=0)
    assert np.linalg.eigvalsh(C)[0] > -1e-12 * np.trace(C)
    u1 = problem.f1
    u2 = problem.f2
    for R, t in feasible_points(5, seed):
        direct = sum(w[i] * (t @ np.cross(u1[i], R @ u2[i])) ** 2 for i in range(n))
        z = lift(R, t)
        for value in (z @ Q0 @ z, seed_form_cost(C, R, t), cost_direct(problem, R, t)):
            assert value == pytest.approx(direct, rel=1e-11, abs=1e-14)


def test_cost_symmetries():
    """(R, +-t), (P_t R, +-t) have equal cost (seed eq. 20-21)."""
    from relpose_ros.geometry.essential import symmetric_candidates

    inst = make_instance(seed=11)
    problem, C = problem_of(inst)
    for R, t in feasible_points(3, seed=4):
        costs = [seed_form_cost(C, Rk, tk) for Rk, tk in symmetric_candidates(R, t)]
        assert np.allclose(costs, costs[0], rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------------- noise-free recovery
@pytest.mark.parametrize("seed", [1, 3, 6])
def test_noise_free_recovery_is_exact_and_certified(seed):
    inst = make_instance(seed=seed, sigma_px=0.0)
    assert inst.baseline > 0.1
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "certified" and res.certified
    assert res.method == "sdp" and res.num_pairs == inst.f1.shape[0]
    assert rot_err_deg(res.R, inst.R) < 1e-6
    assert dir_err_deg(res.t, inst.t) < 1e-6  # direction and sign (cheirality) right
    assert np.linalg.norm(res.t) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(res.R.T @ res.R, np.eye(3), atol=1e-12) and np.linalg.det(res.R) > 0
    assert cheirality_count(inst.f1, inst.f2, res.R, res.t) == inst.f1.shape[0]
    # floor: rounding in C (|lambda_min(C)| ~ eps trace(C)) gives costs ~1e-16 even at ground truth
    assert res.cost < 1e-13 and res.gap <= DEFAULT_ABS_TOL
    lb = verify_certificate(inst.f1, inst.f2, res)
    assert lb == pytest.approx(res.lower_bound, rel=0, abs=1e-12)
    assert len(res.candidates) == 4
    assert any(np.allclose(Rk, res.R) and np.allclose(tk, res.t) for Rk, tk in res.candidates)


def test_minimum_pairs_noise_free_recovery():
    inst = make_instance(seed=1, sigma_px=0.0, num_points=8)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "certified"
    assert rot_err_deg(res.R, inst.R) < 1e-6 and dir_err_deg(res.t, inst.t) < 1e-6


# ---------------------------------------------------------------------------------- seed default config
@pytest.fixture(scope="module")
def default_config_results():
    """100 seeded instances of the seed's default configuration (sigma 0.5 px, N 10, FOV 100 deg,
    |t| <= 2 m): (instance, C, result). Shared by the statistical tests below (~45-60 s)."""
    out = []
    for seed in range(NUM_STAT_INSTANCES):
        inst = make_instance(seed=seed)
        _, C = problem_of(inst)
        out.append((inst, C, solve_relative_pose(inst.f1, inst.f2, method="sdp")))
    return out


def test_default_config_certified_fraction(default_config_results):
    results = [r for _, _, r in default_config_results]
    certified = [r.certified for r in results]
    failed = [(k, r.status, r.gap, r.info.get("sdp_status"), r.info.get("moment_rank"),
               r.info.get("degeneracy")) for k, r in enumerate(results) if not r.certified]
    # 98: with N = 10 the plane test has little power and seed 94's twisted decomposition (1.5 deg
    # away, full cheirality) cannot be excluded (ambiguous); seed 0 is a pure rotation
    assert sum(certified) >= 0.98 * NUM_STAT_INSTANCES, failed
    for r in results:
        assert r.status in STATUSES
        assert r.certified == (r.status == "certified")
        if r.certified:
            assert r.gap == pytest.approx(r.cost - r.lower_bound, abs=1e-18)
            assert r.gap <= tolerance(r.cost)


def test_certified_cost_not_above_eigensolver_from_random_starts(default_config_results):
    """No certified cost exceeds the best 8pt+eig-style local solve from 20 random rotations
    (nor the ground truth's own cost) by more than the certification tolerance."""
    for k, (inst, C, res) in enumerate(default_config_results):
        if not res.certified:
            continue
        starts = random_rotations(NUM_EIG_STARTS, 1000 + k)
        best = min(seed_form_cost(C, *eigensolver(C, R0)) for R0 in starts)
        assert res.cost <= best + tolerance(best), (k, res.cost, best)
        assert res.lower_bound <= best + 1e-15, (k, res.lower_bound, best)
        gt = seed_form_cost(C, inst.R, inst.t)
        assert res.cost <= gt + tolerance(gt) and res.lower_bound <= gt, (k, res.cost, gt)


def test_verify_certificate_agrees_with_lower_bound(default_config_results):
    for inst, _, res in default_config_results:
        assert res.certificate is not None
        lb = verify_certificate(inst.f1, inst.f2, res)
        assert lb == pytest.approx(res.lower_bound, rel=0, abs=1e-12)


# ---------------------------------------------------------------------------------- certificate validity
@pytest.fixture(scope="module")
def one_certified():
    inst = make_instance(seed=1)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.certified
    return inst, res


def _with_cert(res, **kw):
    return dataclasses.replace(res, certificate=dataclasses.replace(res.certificate, **kw))


@pytest.mark.parametrize("eps", [1e-9, 1e-6, 1e-3])
def test_tampered_multipliers_give_lower_bound(one_certified, eps):
    inst, res = one_certified
    lam = np.asarray(res.certificate.multipliers)
    rng = np.random.default_rng(7)
    fake = lam + eps * np.abs(lam).max() * rng.normal(size=lam.shape)
    lb = verify_certificate(inst.f1, inst.f2, _with_cert(res, multipliers=fake))
    assert lb < res.lower_bound
    if eps >= 1e-6:
        assert not is_certified(res.cost, lb, DEFAULT_ABS_TOL, DEFAULT_REL_TOL)


@pytest.mark.parametrize("delta", [1e-12, 1e-9, 1e-6, 1.0])
def test_inflated_rho_cannot_raise_bound_above_cost(one_certified, delta):
    inst, res = one_certified
    lb = verify_certificate(inst.f1, inst.f2, _with_cert(res, rho=res.certificate.rho + delta))
    assert lb <= res.cost
    assert lb < res.lower_bound


def test_certificate_is_tied_to_its_data(one_certified):
    """The same multipliers on other data (one pair moved) do not certify the reported cost."""
    inst, res = one_certified
    f2 = inst.f2.copy()
    f2[0] = f2[1]
    lb = verify_certificate(inst.f1, f2, res)
    problem = validate_bearings(inst.f1, f2)
    assert lb <= seed_form_cost(data_matrix(problem), res.R_certified, res.t_certified)
    assert lb < res.lower_bound - 1e-6


def test_any_multipliers_give_a_valid_bound():
    """rho + 8 min(0, lambda_min(S)) never exceeds the cost of a feasible point, whatever (rho, lam)."""
    rng = np.random.default_rng(5)
    inst = make_instance(seed=2)
    _, C = problem_of(inst)
    Q0 = objective_matrix(C)
    pts = feasible_points(10, seed=9) + [(inst.R, inst.t)]
    min_cost = min(seed_form_cost(C, R, t) for R, t in pts)
    for _ in range(20):
        rho = rng.normal() * 10.0 ** rng.uniform(-8, 1)
        lam = rng.normal(size=505) * 10.0 ** rng.uniform(-8, 0)
        assert lower_bound(rho, np.linalg.eigvalsh(certificate_matrix(Q0, rho, lam)), NORM_SQ) <= min_cost


# ---------------------------------------------------------------------------------- baselines
@pytest.mark.parametrize("method", ["8pt", "8pt+eig"])
def test_baselines_are_not_certified(method):
    inst = make_instance(seed=3)
    res = solve_relative_pose(inst.f1, inst.f2, method=method)
    assert res.method == method
    assert res.lower_bound is None and res.gap is None and res.certificate is None
    assert res.certified is False and res.status == "uncertified"
    assert np.linalg.det(res.R) == pytest.approx(1.0) and np.linalg.norm(res.t) == pytest.approx(1.0)
    assert rot_err_deg(res.R, inst.R) < 5.0 and inst.t @ res.t > 0
    with pytest.raises(ValueError, match="certificate"):
        verify_certificate(inst.f1, inst.f2, res)


@pytest.mark.parametrize("method", ["8pt", "8pt+eig"])
def test_baselines_noise_free_exact(method):
    inst = make_instance(seed=3, sigma_px=0.0)
    res = solve_relative_pose(inst.f1, inst.f2, method=method)
    assert rot_err_deg(res.R, inst.R) < 1e-5 and dir_err_deg(res.t, inst.t) < 1e-5


# ---------------------------------------------------------------------------------- bad input
def _good(n=10):
    inst = make_instance(seed=3, num_points=n)
    return inst.f1.copy(), inst.f2.copy()


def _bad_inputs():
    f1, f2 = _good()
    cases = {
        "f1 (N,2)": (f1[:, :2], f2, None, "shape"),
        "f2 (N,4)": (f1, np.hstack([f2, f2[:, :1]]), None, "shape"),
        "f1 1-D": (f1.reshape(-1), f2, None, "shape"),
        "f2 3-D": (f1, f2[:, :, None], None, "shape"),
        "f1 transposed": (f1.T, f2, None, "shape"),
        "lengths": (f1, f2[:-1], None, "length"),
    }
    for name, (val, row) in {"nan f1": (np.nan, 0), "inf f2": (np.inf, 3), "-inf f1": (-np.inf, 9)}.items():
        a, b = f1.copy(), f2.copy()
        (a if "f1" in name else b)[row, 1] = val
        cases[name] = (a, b, None, "NaN or inf")
    a, b = f1.copy(), f2.copy()
    a[4] = 0.0
    cases["zero f1"] = (a, b, None, "zero")
    a, b = f1.copy(), f2.copy()
    b[7] = 0.0
    cases["zero f2"] = (a, b, None, "zero")
    w = np.ones(10)
    cases["weights length"] = (f1, f2, w[:-1], "weights")
    cases["weights 2-D wrong size"] = (f1, f2, np.ones((10, 2)), "weights")
    for name, val in {"negative": -1.0, "nan": np.nan, "inf": np.inf}.items():
        ww = w.copy()
        ww[2] = val
        cases[f"weights {name}"] = (f1, f2, ww, "weights")
    return cases


BAD = _bad_inputs()


@pytest.mark.parametrize("method", ["sdp", "8pt", "8pt+eig"])
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_raises_value_error_with_reason(case, method):
    f1, f2, w, reason = BAD[case]
    with pytest.raises(ValueError, match=reason):
        solve_relative_pose(f1, f2, method=method, weights=w)


def test_unconvertible_input_raises_value_error():
    f1, f2 = _good()
    with pytest.raises(ValueError, match="complex"):
        solve_relative_pose(f1 + 1e-3j, f2)  # would otherwise drop the imaginary part silently
    with pytest.raises(ValueError, match="complex"):
        solve_relative_pose(f1, f2, weights=np.ones(10) * (1 + 1j))
    with pytest.raises(ValueError):
        solve_relative_pose([["a", "b", "c"]] * 10, f2)
    with pytest.raises(ValueError):
        solve_relative_pose([[1.0, 0.0, 1.0], [1.0, 0.0]] + [[0.0, 0.0, 1.0]] * 8, f2)


@pytest.mark.parametrize("method", ["", "SDP", "sdp ", "7pt", None])
def test_unknown_method_raises(method):
    f1, f2 = _good()
    with pytest.raises(ValueError, match="method"):
        solve_relative_pose(f1, f2, method=method)


def test_bad_tolerances_and_robust_mode_raise():
    f1, f2 = _good()
    with pytest.raises(ValueError, match="rel_tol"):
        solve_relative_pose(f1, f2, method="sdp", rel_tol=1e-2)  # looser than 1e-3 is no certificate
    with pytest.raises(ValueError, match="abs_tol"):
        solve_relative_pose(f1, f2, method="sdp", abs_tol=-1.0)
    with pytest.raises(ValueError, match="robust"):
        solve_relative_pose(f1, f2, method="sdp", robust="no-such-mode")


def test_rows_are_normalized_internally():
    inst = make_instance(seed=6, sigma_px=0.0)
    scale = np.linspace(0.5, 3.0, inst.f1.shape[0])[:, None]
    res = solve_relative_pose(inst.f1 * scale, inst.f2 * 2.0, method="sdp")
    assert res.certified and rot_err_deg(res.R, inst.R) < 1e-6


@pytest.mark.parametrize("method", ["sdp", "8pt", "8pt+eig"])
@pytest.mark.parametrize("n", [0, 1, 5, 7])
def test_fewer_than_eight_pairs_is_insufficient_data(n, method):
    f1, f2 = _good()
    res = solve_relative_pose(f1[:n], f2[:n], method=method)
    assert res.status == "insufficient_data"
    assert res.certified is False and res.lower_bound is None and res.num_pairs == n


def test_zero_weights_do_not_count_as_pairs():
    """All-zero weights (or fewer than 8 positively weighted pairs) carry no pose information:
    insufficient data, not a 'certified' arbitrary pose."""
    f1, f2 = _good()
    res = solve_relative_pose(f1, f2, method="sdp", weights=np.zeros(10))
    assert res.status == "insufficient_data" and not res.certified
    w = np.ones(10)
    w[:3] = 0.0
    res = solve_relative_pose(f1, f2, method="sdp", weights=w)
    assert res.status == "insufficient_data" and not res.certified


def test_weights_change_the_objective():
    inst = make_instance(seed=4)
    w = np.linspace(0.5, 2.0, inst.f1.shape[0])
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp", weights=w)
    assert res.certified
    problem = validate_bearings(inst.f1, inst.f2, w)
    assert res.cost == pytest.approx(cost_direct(problem, res.R_certified, res.t_certified), rel=1e-9, abs=1e-18)
    assert verify_certificate(inst.f1, inst.f2, res) == pytest.approx(res.lower_bound, rel=0, abs=1e-12)


# ---------------------------------------------------------------------------------- solver failure
class _Boom(RuntimeError):
    pass


def _raise(*args, **kwargs):
    raise _Boom("simulated Clarabel failure")


@pytest.mark.parametrize("where", ["solve_relaxation", "clarabel"])
def test_solver_failure_is_reported_never_certified(monkeypatch, where):
    if where == "solve_relaxation":
        monkeypatch.setattr(pipeline_mod, "solve_relaxation", _raise)
        monkeypatch.setattr(sdp_mod, "solve_relaxation", _raise)
    else:
        monkeypatch.setattr(sdp_mod.clarabel, "DefaultSolver", _raise)
    inst = make_instance(seed=3)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status == "solver_failure"
    assert res.certified is False
    assert res.R is not None and res.t is not None  # best available candidate still returned
    assert np.isfinite(res.cost)


def test_garbage_solver_output_never_gives_false_certificate(monkeypatch):
    """A Clarabel return far from optimal (dual value above the optimum, meaningless Z and
    multipliers) must not produce a bound above any feasible cost."""
    def garbage(Q0, *args, **kwargs):
        rng = np.random.default_rng(0)
        G = rng.normal(size=(N_Z, N_Z))
        return SdpSolution(Z=G @ G.T, rho=1.0, lam=rng.normal(size=505), status="InsufficientProgress",
                           iterations=200)

    monkeypatch.setattr(pipeline_mod, "solve_relaxation", garbage)
    monkeypatch.setattr(sdp_mod, "solve_relaxation", garbage)
    inst = make_instance(seed=3)
    _, C = problem_of(inst)
    res = solve_relative_pose(inst.f1, inst.f2, method="sdp")
    assert res.status in STATUSES
    if res.lower_bound is not None:
        assert res.lower_bound <= seed_form_cost(C, inst.R, inst.t)
        lb = verify_certificate(inst.f1, inst.f2, res)
        assert lb == pytest.approx(res.lower_bound, rel=0, abs=1e-12)
    if res.certified:
        assert res.gap <= tolerance(res.cost)


@pytest.mark.parametrize("method", ["fast", "auto"])
def test_one_heavy_weight_does_not_loosen_the_certificate(method):
    """Review finding: with abs_tol per *mean* weight, one pair at 1e6 among seven at 1 allowed a gap
    of 1.25e-4 (38x the optimal cost) and certified a pose 24% above the best local minimum. The
    unit is now the smallest positive weight: certified implies within 1e-9 (unit weight) of any
    feasible cost we can find."""
    from relpose_ros.local.lm import refine_lm_essential
    from relpose_ros.problem import validate_bearings

    inst = make_instance(seed=4, num_points=8, sigma_px=2.0, fov_deg=60)
    w = np.ones(8)
    w[0] = 1e6
    res = solve_relative_pose(inst.f1, inst.f2, method=method, weights=w)
    problem = validate_bearings(inst.f1, inst.f2, w)
    rng = np.random.default_rng(0)
    best = np.inf
    for R0 in Rotation.random(40, random_state=1).as_matrix():
        t0 = rng.normal(size=3)
        R, t, _ = refine_lm_essential(problem.essential_data, R0, t0 / np.linalg.norm(t0))
        best = min(best, cost_direct(problem, R, t))
    assert best < 2.7e-6  # the better minimum the review found (2.63e-6) is reachable
    if res.certified:
        assert res.cost <= best + max(DEFAULT_ABS_TOL, DEFAULT_REL_TOL * best)
    assert res.gap is None or res.certified == (res.gap <= max(DEFAULT_ABS_TOL, DEFAULT_REL_TOL * res.cost))


def test_abs_tol_above_its_cap_is_rejected():
    inst = make_instance(seed=0, num_points=20)
    with pytest.raises(ValueError, match="abs_tol"):
        solve_relative_pose(inst.f1, inst.f2, abs_tol=1e-3)
    with pytest.raises(ValueError, match="abs_tol"):
        solve_relative_pose(inst.f1, inst.f2, abs_tol=float("inf"))
