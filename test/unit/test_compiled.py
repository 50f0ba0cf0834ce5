"""The compiled kernels (relpose_ros/compiled/) against their pure-numpy oracle
(test/fast_path_oracle.py) on seeded instances: data matrix, LM, dual certificate, degeneracy
statistics, and the whole fast solve (R, t, cost, bound to 1e-9 relative). Also: the kernels
release the GIL and are cached on disk."""
import threading

import numpy as np
import pytest

import fast_path_oracle as oracle
from relpose_ros.certificate.essential16.dual import certify_local
from relpose_ros.certificate.essential16.pipeline import STRICT_MARGIN
from relpose_ros.compiled import data as compiled_data
from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.degeneracy.planar import homography_dlt
from relpose_ros.degeneracy.pure_rotation import m_matrix
from relpose_ros.linalg import trace_scale
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_data_matrix, validate_bearings

REL = 1e-9
FLOOR = 1e-18  # absolute: noise-free instances have costs ~1e-28, pure rounding
SETTINGS = [{}, {"sigma_px": 2.0, "num_points": 8, "fov_deg": 60.0}, {"num_points": 100},
            {"num_points": 1000}, {"sigma_px": 0.0, "num_points": 30}]


def _instances(k=8):
    for j, cfg in enumerate(SETTINGS):
        for s in range(k):
            inst = make_instance(seed=100 * j + s, **cfg)
            w = np.random.default_rng(s).uniform(0.2, 3.0, inst.f1.shape[0]) if s % 2 else None
            yield validate_bearings(inst.f1, inst.f2, w)


def _close(a, b, scale=None):
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = max(np.abs(b).max(), 1e-300) if scale is None else scale
    return np.abs(a - b).max() <= REL * s + FLOOR


def test_data_matrix_matches_oracle():
    for p in _instances():
        assert _close(essential_data_matrix(p.f1, p.f2, p.weights),
                      oracle.essential_data_matrix(p.f1, p.f2, p.weights))


def test_data_matrix_is_not_symmetric_by_accident():
    """A wrong Kronecker order would still give a symmetric PSD matrix: check f1^T E f2 = a . vec(E)."""
    p = next(_instances())
    E = np.arange(9.0).reshape(3, 3)
    CE = compiled_data.essential_data_matrix(p.f1[:1].copy(), p.f2[:1].copy(), np.ones(1))
    r = p.f1[0] @ E @ p.f2[0]
    assert np.isclose(E.reshape(-1, order="F") @ CE @ E.reshape(-1, order="F"), r * r, rtol=1e-12)


def test_lm_matches_oracle():
    for p in _instances():
        CE = p.essential_data
        R0, t0 = linear_start(CE)
        R, t, it = refine_lm_essential(CE, R0, t0)
        Ro, to, ito = oracle.refine_lm_essential(CE, R0, t0)
        assert it == ito
        assert _close(R, Ro, 1.0) and _close(t, to, 1.0)


def test_certificate_matches_oracle():
    for p in _instances():
        CE = p.essential_data
        CEs = CE * trace_scale(CE)
        R, t, _ = oracle.refine_lm_essential(CE, *linear_start(CE))
        fc = certify_local(CEs, R, t, target=-STRICT_MARGIN)
        rho, lam, lb, iters = oracle.certify_local(CEs, R, t, target=-STRICT_MARGIN)
        assert fc.newton_iterations == iters
        assert _close(fc.rho, rho, 1.0) and _close(fc.lower_bound, lb, 1.0)  # trace(CEs) = 1
        assert _close(fc.lam, lam, 1.0)


def test_degeneracy_statistics_match_oracle():
    for p in _instances():
        CE = p.essential_data
        R, t, _ = refine_lm_essential(CE, *linear_start(CE))
        got = compiled_degeneracy.parallax_stats(p.f1, p.f2, p.weights, CE, R, t)
        want = oracle.parallax_stats(p.f1, p.f2, p.weights, CE, R, t)
        assert _close(got[0], want[0], 1.0)
        assert _close(got[1], want[1]) and _close(got[2], want[2])  # S_rot, S_epi
        assert _close(1.0 / got[3], 1.0 / want[3], 1.0)  # lambda_1 / lambda_2: ill-conditioned the other way up
        assert _close(m_matrix(p, R), oracle.m_matrix(CE, R))
        H, Ho = homography_dlt(CE), oracle.homography_dlt(CE)
        H = H * np.sign(np.vdot(H, Ho))  # an eigenvector's sign is arbitrary
        assert _close(H, Ho, 1.0)
        assert _close(compiled_degeneracy.homography_cost(p.f1, p.f2, p.weights, H),
                      oracle.homography_cost(p.f1, p.f2, p.weights, Ho))


def test_fast_solve_matches_oracle_pipeline():
    """The whole fast path (first start, as solve_fast runs it) through the package vs the oracle:
    R, t, cost and bound to 1e-9 relative."""
    n_cert = 0
    for p in _instances():
        res = solve_relative_pose(p.f1, p.f2, method="fast", weights=p.weights, refine=None)
        if res.info.get("local_starts") != 1 or res.status == "pure_rotation":
            continue
        CE = p.essential_data
        s = trace_scale(CE)
        R, t, _ = oracle.refine_lm_essential(CE * s, *linear_start(CE))
        _, _, lb, _ = oracle.certify_local(CE * s, R, t, target=-STRICT_MARGIN)
        f = float(p.weights @ ((np.cross(p.f1, p.f2 @ R.T) @ t) ** 2))
        match = min(np.abs(res.R - Rk).max() for Rk, _ in res.candidates)
        assert match <= REL, match  # the result is one of the 4 symmetric copies of the oracle's
        assert abs(abs(res.t @ t) - 1.0) <= REL
        assert _close(res.cost, f)
        # the bound is rho + 5 lambda_min(S) of a trace-normalized S: rounding is absolute there
        assert abs(res.lower_bound * s - lb) <= REL * abs(lb) + 1e-14, (res.lower_bound * s, lb)
        n_cert += res.certified
    assert n_cert >= 20


def _ticks_while(fn) -> int:
    """How often this thread can count while another thread runs fn once."""
    done = threading.Event()
    th = threading.Thread(target=lambda: (fn(), done.set()))
    ticks = 0
    th.start()
    while not done.is_set():
        ticks += 1
    th.join()
    return ticks


def test_kernels_release_the_gil():
    """While one thread is inside a kernel (C_E of a million pairs), another keeps running Python;
    the same function compiled without nogil blocks it (the control shows the test can fail)."""
    import numba

    rng = np.random.default_rng(0)
    f1, f2, w = rng.normal(size=(1_000_000, 3)), rng.normal(size=(1_000_000, 3)), np.ones(1_000_000)
    holding = numba.njit(nogil=False)(compiled_data.essential_data_matrix.py_func)
    holding(f1[:10], f2[:10], w[:10])
    compiled_data.essential_data_matrix(f1[:10], f2[:10], w[:10])
    seen = []
    for _ in range(5):  # a loaded machine may starve either thread once; without nogil no round passes
        free = _ticks_while(lambda: compiled_data.essential_data_matrix(f1, f2, w))
        held = _ticks_while(lambda: holding(f1, f2, w))
        seen.append((free, held))
        if free > 3 * held:
            break
    assert free > 3 * held, seen


@pytest.mark.parametrize("kernel", ["essential_data_matrix"])
def test_kernels_are_cached_on_disk(kernel):
    disp = getattr(compiled_data, kernel)
    assert disp._cache.cache_path, "cache=True: compiled code is stored on disk"
    assert disp.stats.cache_hits or disp.stats.cache_misses


def test_linear_start_and_cheirality_match_oracle():
    from relpose_ros.geometry.cheirality import cheirality_counts

    from relpose_ros.geometry.essential import decompose_essential

    for p in _instances():
        CE = p.essential_data
        R, t = linear_start(CE)
        ev, V = np.linalg.eigh(CE)
        # the smallest eigenvector's sign is LAPACK's choice, and with it which of the 4
        # equal-cost decompositions comes first; its rounding grows with 1 / (lambda_2 - lambda_1)
        tol = REL + 1e-15 * ev[-1] / (ev[1] - ev[0])
        cands = decompose_essential(V[:, 0].reshape(3, 3, order="F"))
        assert min(max(np.abs(R - Rk).max(), np.abs(t - tk).max()) for Rk, tk in cands) <= tol
        Ro, to = oracle.linear_start(CE)
        for Rk, tk in [(R, t), (Ro.T, -to)]:
            assert cheirality_counts(p.f1, p.f2, Rk, tk) == oracle.cheirality_counts(p.f1, p.f2, Rk, tk)


def test_validation_and_cost_passes_match_oracle():
    from relpose_ros.compiled.data import unit_rows
    from relpose_ros.problem import epipolar_cost

    rng = np.random.default_rng(5)
    for p in _instances(4):
        raw = p.f1 * rng.uniform(0.1, 10.0, (p.f1.shape[0], 1))
        u, st = unit_rows(raw)
        uo, sto = oracle.unit_rows(raw)
        assert st == sto == 0 and np.array_equal(u, uo)  # the same operations: bit for bit
        R, t = linear_start(p.essential_data)
        assert _close(epipolar_cost(p, R, t), oracle.epipolar_cost(p.f1, p.f2, p.weights, R, t))
    for bad, code in [(np.nan, 1), (np.inf, 1), (0.0, 2)]:
        f = rng.normal(size=(10, 3))
        f[4] = bad
        assert unit_rows(f)[1] == oracle.unit_rows(f)[1] == code
        with pytest.raises(ValueError, match="NaN or inf" if code == 1 else "zero vectors"):
            validate_bearings(f, rng.normal(size=(10, 3)))
