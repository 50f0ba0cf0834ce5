"""The compiled kernels (relpose_ros/compiled/) against their pure-numpy oracle
(test/fast_path_oracle.py) on seeded instances: data matrix, LM, dual certificate, degeneracy
statistics, and the whole fast solve, stage by stage and as the one fused kernel (R, t, cost,
bound and the degeneracy statistics to 1e-9 relative); the fused solve is bit for bit the
stage-by-stage Python path. Also: the kernels release the GIL and are cached on disk."""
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


def _unit_rows_equal(u, uo) -> bool:
    """Unit rows to a few ulps (the kernel multiplies by 1 / |f|, the oracle divides twice)."""
    return u.shape == uo.shape and np.abs(u - uo).max(initial=0.0) <= 4 * np.finfo(float).eps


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
        m = np.cross(p.f1, p.f2 @ R.T)  # M(R) summed from the bearings (the refinement's translation starts)
        assert _close(compiled_degeneracy.m_from_pairs(p.f1, p.f2, R, p.weights), (m * p.weights[:, None]).T @ m)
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


@pytest.mark.parametrize("kernel", ["data.essential_data_matrix", "fast_solve.fast_solve"])
def test_kernels_are_cached_on_disk(kernel):
    import importlib

    module, name = kernel.split(".")
    disp = getattr(importlib.import_module(f"relpose_ros.compiled.{module}"), name)
    disp(*_FIRST_CALL[kernel]())  # the counters below are per process
    assert disp._cache.cache_path, "cache=True: compiled code is stored on disk"
    assert disp.stats.cache_hits or disp.stats.cache_misses


def _fast_solve_args():
    from relpose_ros.certificate.essential16.pipeline import _fused_constants

    p = next(_instances())
    return (p.f1, p.f2, p.weights, 5, *_fused_constants())


_FIRST_CALL = {"data.essential_data_matrix": lambda: (lambda p: (p.f1, p.f2, p.weights))(next(_instances())),
               "fast_solve.fast_solve": _fast_solve_args}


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
    from relpose_ros.compiled.data import validated_pairs
    from relpose_ros.problem import epipolar_cost

    rng = np.random.default_rng(5)
    for p in _instances(4):
        raw = p.f1 * rng.uniform(0.1, 10.0, (p.f1.shape[0], 1))
        u, u2, st, n_eff, _, _ = validated_pairs(raw, p.f2, p.weights, 1e-100, 1e100)
        uo, sto = oracle.unit_rows(raw)
        assert st == sto == 0 and _unit_rows_equal(u, uo) and _unit_rows_equal(u2, p.f2)
        assert n_eff == np.count_nonzero(p.weights > 0)
        R, t = linear_start(p.essential_data)
        assert _close(epipolar_cost(p, R, t), oracle.epipolar_cost(p.f1, p.f2, p.weights, R, t))
    for bad, code in [(np.nan, 1), (np.inf, 1), (0.0, 2), (1e-13, 2), (1e200, 0), (1e-150, 2)]:
        f = rng.normal(size=(10, 3))
        f[4] = bad
        assert validated_pairs(f, f, np.ones(10), 1e-100, 1e100)[2] == oracle.unit_rows(f)[1] == code
        if code == 0:  # huge rows: the scaled branch normalizes them too
            u = validated_pairs(f, f, np.ones(10), 1e-100, 1e100)[0]
            assert _unit_rows_equal(u, oracle.unit_rows(f)[0])
            continue
        with pytest.raises(ValueError, match="NaN or inf" if code == 1 else "zero vectors"):
            validate_bearings(f, rng.normal(size=(10, 3)))


# ------------------------------------------------------------------ the fused fast solve
DEGENERATE = [{"planar": True, "num_points": 40}, {"translation": 0.0, "num_points": 30},
              {"translation": 0.02, "num_points": 12}, {"planar": True, "num_points": 12, "sigma_px": 0.0}]


def _raw_instances(settings, k):
    """(f1 with non-unit rows, f2, weights or None, some zero weights) per seed."""
    for j, cfg in enumerate(settings):
        for s in range(k):
            inst = make_instance(seed=500 + 100 * j + s, **cfg)
            n = inst.f1.shape[0]
            rng = np.random.default_rng(s)
            w = None if s % 3 == 0 else rng.uniform(0.2, 3.0, n)
            if s % 3 == 2:
                w[rng.integers(0, n, 2)] = 0.0
            yield inst.f1 * rng.uniform(0.5, 2.0, (n, 1)), inst.f2, w


def oracle_homography_sq(f1, f2, H):
    from relpose_ros.geometry.residuals import homography_sq

    return homography_sq(f1, f2, H)


def _oracle_solve(f1, f2, w):
    """The numpy oracle of the fused kernel: unit rows, C_E, linear start, LM, certificate,
    cheirality vote over the 4 symmetric copies, epipolar cost, homography."""
    from relpose_ros.geometry.essential import symmetric_candidates

    u1, u2 = oracle.unit_rows(f1)[0], oracle.unit_rows(f2)[0]
    w = np.ones(len(u1)) if w is None else w
    CE = oracle.essential_data_matrix(u1, u2, w)
    s = trace_scale(CE)
    R, t, _ = oracle.refine_lm_essential(CE * s, *oracle.linear_start(CE))
    _, _, lb, _ = oracle.certify_local(CE * s, R, t, target=-STRICT_MARGIN)
    cands = symmetric_candidates(R, t)
    counts = [c for Rk, tk in cands[::2] for c in oracle.cheirality_counts(u1, u2, Rk, tk)]
    Rc, tc = cands[int(np.argmax(counts))]
    keep = w > 0
    H = oracle.homography_dlt(CE)
    return dict(R=R, t=t, Rc=Rc, tc=tc, n_front=max(counts), cost=oracle.epipolar_cost(u1, u2, w, Rc, tc),
                lb=lb / s, s=s, H=H, s_h=oracle.homography_cost(u1[keep], u2[keep], w[keep], H), u1=u1, CE=CE)


def test_fused_solve_matches_oracle():
    """The one-kernel fast solve against the numpy oracle on seeded instances (generic and
    degenerate, weighted, zero weights): unit rows, C_E, R, t, cost and bound to 1e-9 relative,
    the cheirality vote, and the degeneracy statistics (Kabsch rotation, rotation-only, Sampson
    and homography costs, the M(R) eigenvalue ratio)."""
    from relpose_ros.certificate.essential16.pipeline import solve_fast_fused

    n_compared = 0
    # not the noise-free plane: C_E has a 3-dimensional null space there, and which of its global
    # minima the linear start reaches is the eigensolver's arbitrary choice
    for f1, f2, w in _raw_instances(SETTINGS + DEGENERATE[:3], 4):
        fs = solve_fast_fused(f1, f2, w, 5, 1e-9, 1e-6)
        want = _oracle_solve(f1, f2, w)
        assert _unit_rows_equal(fs.problem.f1, want["u1"])
        assert _close(fs.problem.essential_data, want["CE"])
        if fs.out is None:  # first start not certified: the Python path takes over
            continue
        n_compared += 1
        assert min(np.abs(fs.out.R - Rk).max() for Rk, _ in fs.candidates) <= REL
        assert abs(abs(fs.out.t @ want["t"]) - 1.0) <= REL
        R, t = fs.candidates[fs.choice]
        assert np.abs(R - want["Rc"]).max() <= REL and np.abs(t - want["tc"]).max() <= REL
        assert fs.n_front == want["n_front"]
        assert _close(fs.cost, want["cost"])
        assert abs(fs.out.lower_bound - want["lb"]) * want["s"] <= REL * abs(want["lb"] * want["s"]) + 1e-14
        R_o, s_rot, s_epi, ratio = fs.parallax
        keep = fs.problem.weights > 0  # the statistics at the kernel's pose (itself compared above)
        u1, u2, wk = fs.problem.f1[keep], fs.problem.f2[keep], fs.problem.weights[keep]
        Ro_o, s_rot_o, s_epi_o, ratio_o = oracle.parallax_stats(u1, u2, wk, want["CE"], R, t)
        assert _close(R_o, Ro_o, 1.0) and _close(s_rot, s_rot_o) and _close(s_epi, s_epi_o)
        assert _close(1.0 / ratio, 1.0 / ratio_o, 1.0)
        if fs.problem.num_effective < 9:  # no plane test below 9 pairs
            assert fs.homography is None
            continue
        H, s_h, h_max = fs.homography
        assert _close(H * np.sign(np.vdot(H, want["H"])), want["H"], 1.0) and _close(s_h, want["s_h"])
        assert _close(h_max, float((wk * oracle_homography_sq(u1, u2, H)).max()))
    assert n_compared >= 25


def _fields(res):
    import dataclasses

    out = {f.name: getattr(res, f.name) for f in dataclasses.fields(res) if f.name not in ("solve_time_s",
                                                                                           "certificate")}
    if res.certificate is not None:
        c = res.certificate
        out["certificate"] = (c.formulation, c.rho, c.multipliers, c.min_eigenvalue, c.weights, c.null_dim)
    return out


def _same(x, y, atol: float) -> bool:
    """Equal, floats to 1e-9 relative plus atol (rounding of the bound, absolute in the scaled
    units), everything else (statuses, labels, counts, keys) exactly."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape or x.dtype.kind != y.dtype.kind:
            return False
        if x.dtype.kind != "f":
            return np.array_equal(x, y)
        nan = np.isnan(y)
        if not np.array_equal(np.isnan(x), nan):
            return False
        return bool(np.all(np.abs(x[~nan] - y[~nan]) <= REL * np.abs(y[~nan]).max(initial=0.0) + atol))
    if isinstance(y, (tuple, list)):
        return len(x) == len(y) and all(_same(a, b, atol) for a, b in zip(x, y))
    if isinstance(y, dict):
        return set(x) == set(y) and all(_same(x[k], y[k], atol) for k in y)
    if isinstance(y, float) and not isinstance(x, bool):
        if np.isnan(y):
            return isinstance(x, float) and np.isnan(x)
        return isinstance(x, float) and abs(x - y) <= REL * abs(y) + atol
    return x == y


def test_fused_solve_equals_the_python_path():
    """solve_relative_pose (fast, auto; no robust mode, no refinement) through the fused kernel
    gives the result of the stage-by-stage Python path (validate_bearings, then core._solve) on
    seeded instances: statuses certified, pure_rotation, ambiguous and insufficient_data, every
    field (pose, cost, bound, labels, alternatives, info, multipliers); floats to 1e-9 relative
    (the fused pass shares the per-candidate terms, so the last bits differ), plus 1e-13 trace(C_E)
    absolute (the bound's rounding), the rest exactly."""
    import time

    from relpose_ros import core

    seen = set()
    settings = SETTINGS[:3] + DEGENERATE + [{"num_points": 6}]
    for k, (f1, f2, w) in enumerate(_raw_instances(settings, 3)):
        # auto differs from fast only after the first start (the same Python path in both): on
        # the seed default and N = 100, where it rarely needs the SDP
        for method in ("fast", "auto") if k // 3 in (0, 2) else ("fast",):
            for min_pairs in (8, 5):
                got = solve_relative_pose(f1, f2, method=method, weights=w, refine=None, min_pairs=min_pairs)
                problem = validate_bearings(f1, f2, w)
                want = core._solve(problem, method, w, 1e-9, 1e-6, min_pairs, time.perf_counter())
                atol = 1e-13 * np.trace(problem.essential_data)
                a, b = _fields(got), _fields(want)
                assert [k for k in b if not _same(a[k], b[k], atol)] == [], (method, min_pairs, got.status)
                seen.add(got.status)
    assert {"certified", "pure_rotation", "ambiguous", "insufficient_data"} <= seen, seen


@pytest.mark.parametrize("case", ["nan", "zero", "negative weight", "weight range", "too few"])
def test_fused_solve_validates_like_validate_bearings(case):
    rng = np.random.default_rng(3)
    f1, f2, w = rng.normal(size=(12, 3)), rng.normal(size=(12, 3)), rng.uniform(1, 2, 12)
    if case == "nan":
        f2[3, 1] = np.nan
    elif case == "zero":
        f1[5] = 0.0
    elif case == "negative weight":
        w[2] = -1.0
    elif case == "weight range":
        w[2] = 1e-120
    else:
        w[:6] = 0.0
    if case == "too few":
        res = solve_relative_pose(f1, f2, method="fast", weights=w)
        assert res.status == "insufficient_data" and res.info["reason"].startswith("6 pairs")
        return
    with pytest.raises(ValueError) as fused:
        solve_relative_pose(f1, f2, method="fast", weights=w)
    with pytest.raises(ValueError) as python:
        validate_bearings(f1, f2, w)
    assert str(fused.value) == str(python.value)


def _symmetric_cases(rng):
    """Dense, PSD, rank-deficient, diagonal, one nonzero entry, a tiny repeated spectrum, and the
    data matrices of seeded instances (noise-free included)."""
    for n in (1, 2, 3, 4, 9):
        for k in range(12):
            X = rng.standard_normal((n, n))
            Y = rng.standard_normal((n, max(n - 3, 1)))
            Q = np.linalg.qr(X)[0]
            yield [X + X.T, X @ X.T, Y @ Y.T, np.diag(X[0]), np.diag(np.r_[1.0, np.zeros(n - 1)]),
                   1e-30 * Q @ np.diag(np.r_[0.0, np.ones(n - 1)]) @ Q.T][k % 6]
    for p in _instances(2):
        yield p.essential_data


def test_small_eigensolver_matches_lapack():
    """compiled.eigen.eigh_small (the 9x9 eigenproblems of the linear start and the homography)
    against LAPACK: eigenvalues to 1e-14 of the largest, orthonormal vectors with A V = V diag(d)."""
    from relpose_ros.compiled.eigen import eigh_small

    for A in _symmetric_cases(np.random.default_rng(7)):
        d, V = eigh_small(A)
        scale = max(np.abs(A).max(), 1e-300)
        assert np.all(np.diff(d) >= 0)
        assert np.abs(d - np.linalg.eigvalsh(A)).max() <= 1e-14 * scale
        assert np.abs(A @ V - V * d).max() <= 1e-14 * scale
        assert np.abs(V.T @ V - np.eye(len(d))).max() <= 1e-14


def test_small_eigensolver_flags_non_finite_input():
    from relpose_ros.compiled.eigen import eigh_small

    d, V = eigh_small(np.array([[1.0, np.inf], [np.inf, 2.0]]))
    assert np.isnan(d).all() and np.isnan(V).all()


def test_sparse_products_are_the_dense_ones_bit_for_bit():
    """The canonical-frame constants enter the certificate as their nonzeros: every sparse product
    adds the same terms in the same order as the dense one, so the numbers are identical."""
    from relpose_ros.certificate.essential16.dual import _canonical, _nonzeros
    from relpose_ros.compiled import dense

    k = _canonical()
    rng = np.random.default_rng(3)
    C = rng.standard_normal((9, 9))
    C = C @ C.T
    for K in (k.W_E, k.P.T.copy(), np.ascontiguousarray(k.A0_lin[:9])):
        assert np.array_equal(dense.sparse_congruence(C, *_nonzeros(K), K.shape[1]), dense.congruence(C, K))
    for A in (k.P, k.A0_lin):
        x = rng.standard_normal(A.shape[1])
        assert np.array_equal(dense.sparse_matvec(*_nonzeros(A), x, A.shape[0]), dense.matvec(A, x))
    Af = np.ascontiguousarray(k.dirs.reshape(k.dirs.shape[0], -1))
    mu = rng.standard_normal(Af.shape[0])
    assert np.array_equal(dense.sparse_vecmat(mu, *_nonzeros(Af), Af.shape[1]), dense.vecmat(mu, Af))
    assert len(_nonzeros(k.A0_lin)[1]) < 0.1 * k.A0_lin.size  # the point of it (rounding of zeros dropped)


def test_packed_constants_unpack_to_the_arrays():
    """compiled.fast_solve's constants travel in two buffers: each view is the array packed."""
    from relpose_ros.compiled import fast_solve as fsk

    rng = np.random.default_rng(2)
    floats = [rng.standard_normal(s) for s in ((3, 3), (9,), (2, 3, 4), (1,))]
    ints = [rng.integers(0, 9, (5, 2))]
    fk, ik, layout = fsk.pack_constants(floats, ints)
    assert np.array_equal(fsk._v2(fk, layout, 0), floats[0]) and np.array_equal(fsk._v1(fk, layout, 1), floats[1])
    assert np.array_equal(fsk._v3(fk, layout, 2), floats[2]) and np.array_equal(fsk._v1(fk, layout, 3), floats[3])
    assert np.array_equal(fsk._v2(ik, layout, 4), ints[0])


def test_projection_onto_so3_matches_numpy():
    """compiled.dense.project_so3 (U, V from compiled.dense.proper_svd3) against the numpy SVD with
    the det fix: generic, negative determinant, rank 2, close and equal singular values, rank 1
    (the LAPACK fallback); proper_svd3's factors are rotations that reproduce M."""
    from relpose_ros.compiled.dense import project_so3, proper_svd3
    from relpose_ros.geometry.so3 import project_so3 as project_np

    rng = np.random.default_rng(11)
    Q = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    cases = [rng.standard_normal((3, 3)) for _ in range(50)]
    cases += [Q @ np.diag(s) @ np.linalg.qr(rng.standard_normal((3, 3)))[0].T
              for s in ([1, 1, 0], [1, 1, 1e-9], [1, 0.1, 0.1 + 1e-12], [2, 2, 2], [1, 1e-7, 0], [3, -1, 0.5])]
    for M in cases:
        R = project_so3(M)
        assert np.abs(R - project_np(M)).max() <= 1e-12
        U, V = proper_svd3(M)
        for A in (U, V):
            assert np.abs(A.T @ A - np.eye(3)).max() <= 1e-14 and np.linalg.det(A) > 0
        s = np.diag(U.T @ M @ V)
        assert np.abs(U @ np.diag(s) @ V.T - M).max() <= 1e-12 * np.abs(M).max()
