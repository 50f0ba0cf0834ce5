"""Local starts of the fast path (relpose_ros/starts.py): geometry of the candidates, the batched
LM, and that the first start reaches the SDP's certified optimum where the linear start does not."""
import numpy as np
import pytest

from relpose_ros.local import starts as S
from relpose_ros.certificate.bound import is_certified
from relpose_ros.geometry.so3 import skew
from relpose_ros.certificate.shor40.lifting import data_matrix
from relpose_ros.certificate.shor40.pipeline import solve_seed_sdp
from relpose_ros.geometry.essential import decompose_essential
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_data_matrix, validate_bearings
from relpose_ros.data.synthetic import make_instance

HARD = {"num_points": 8, "sigma_px": 2.0, "fov_deg": 60.0}


def _cost(CE, R, t):
    e = (skew(t) @ R).T.reshape(-1)
    return float(e @ CE @ e)


def _CE(inst):
    p = validate_bearings(inst.f1, inst.f2)
    return essential_data_matrix(p.f1, p.f2, p.weights)


def test_frames_are_essential_decompositions():
    CE = _CE(make_instance(seed=3, **HARD))
    Es = S.null_space_candidates(CE, 10)
    assert Es.shape == (10, 3, 3)
    U, V = S.frames_from_essentials(Es)
    for k in range(10):
        R, t = U[k] @ V[k].T, U[k][:, 2]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
        # [t]x R is the essential projection of E_k, up to sign and scale
        Uk, _, Vtk = np.linalg.svd(Es[k])
        P = Uk @ np.diag([1.0, 1.0, 0.0]) @ Vtk
        E = skew(t) @ R
        assert abs(np.sum(E * P)) / (np.linalg.norm(E) * np.linalg.norm(P)) == pytest.approx(1.0, abs=1e-12)


def test_batch_lm_descends_to_the_same_minima_as_refine_lm():
    CE = _CE(make_instance(seed=5, **HARD))
    CE = CE / np.trace(CE)
    U, V = S.frames_from_essentials(S.null_space_candidates(CE, 6))
    f0 = S._costs(CE, U, V)
    U2, V2, f2 = S.batch_lm(CE, U, V, iters=2)
    assert np.all(f2 <= f0 + 1e-18)
    _, _, f = S.batch_lm(CE, U2, V2, iters=60)
    assert f.min() == pytest.approx(min(_cost(CE, *refine_lm_essential(CE, U[k] @ V[k].T, U[k][:, 2])[:2])
                                        for k in range(6)), rel=1e-8)


def test_starts_sorted_scale_free_and_unit():
    CE = _CE(make_instance(seed=7, **HARD))
    st = S.essential_starts(CE)
    assert len(st) == 2
    c = [_cost(CE, R, t) for R, t in st]
    assert c[0] <= c[1]
    for R, t in st:
        assert np.linalg.norm(t) == pytest.approx(1.0) and np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    st2 = S.essential_starts(1e7 * CE)
    assert all(np.allclose(a[0], b[0]) and np.allclose(a[1], b[1]) for a, b in zip(st, st2))


def test_first_start_reaches_the_sdp_optimum_more_often_than_the_linear_start():
    """On the first 20 hard instances the SDP certifies, LM from essential_starts()[0] reaches the
    certified optimum on every one (measured 188/188 on 200 seeds); from the linear start it misses
    on several (seeds 5, 12, 13, 15 with the LM of commit 89e588c)."""
    n_cert = n_first = n_linear = 0
    for seed in range(20):
        inst = make_instance(seed=seed, **HARD)
        problem = validate_bearings(inst.f1, inst.f2)
        out = solve_seed_sdp(data_matrix(problem), problem.essential_data)
        if not is_certified(out.cost, out.lower_bound, 1e-9, 1e-6):
            continue
        n_cert += 1
        CE = _CE(inst)
        CE = CE / np.trace(CE)
        f_opt = out.cost / np.trace(_CE(inst))
        reach = lambda R0, t0: _cost(CE, *refine_lm_essential(CE, R0, t0)[:2]) <= f_opt * (1 + 1e-6)  # noqa
        n_first += reach(*S.essential_starts(CE)[0])
        n_linear += reach(*decompose_essential(np.linalg.eigh(CE)[1][:, 0].reshape(3, 3, order="F"))[0])
    assert n_cert >= 15
    assert n_first == n_cert
    assert n_first > n_linear
