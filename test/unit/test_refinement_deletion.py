"""local/refinement.py: the deletion test (leave-one-out residuals) that drops a high-leverage mismatch."""
from __future__ import annotations

import numpy as np

from relpose_ros.bench.metrics import direction_error_deg
from relpose_ros.data.synthetic import make_instance
from relpose_ros.local.refinement import deletion_residuals, refine_certified
from relpose_ros.local.sampson import refine, residuals


def _planted(seed: int, tilt_deg: float = 40.0):
    """A 1.5 cm baseline (a few px of parallax) plus one mismatch with ~300 px of parallax placed
    exactly on the epipolar plane of a translation tilt_deg away from the true one."""
    f = 800.0
    inst = make_instance(seed, num_points=60, sigma_px=1.0, fov_deg=60, translation=0.015, max_depth=4,
                         focal_px=f)
    axis = np.cross(inst.t, [0.0, 0.0, 1.0])
    a = np.radians(tilt_deg)
    k = axis / np.linalg.norm(axis)
    t_wrong = inst.t * np.cos(a) + np.cross(k, inst.t) * np.sin(a)
    b1 = np.array([0.05, -0.1, 1.0]) / np.linalg.norm([0.05, -0.1, 1.0])
    away = t_wrong - (t_wrong @ b1) * b1  # on the great circle through b1 and the wrong epipole
    g = b1 * np.cos(0.35) - away / np.linalg.norm(away) * np.sin(0.35)  # R f2, 0.35 rad from f1
    f1 = np.vstack([inst.f1, b1])
    f2 = np.vstack([inst.f2, inst.R.T @ g])
    return inst, f1, f2, f, t_wrong


def test_deletion_residual_is_the_leave_one_out_residual():
    """For a low-leverage pair, |e|/(1-h) matches the residual of the refit without that pair."""
    inst = make_instance(3, num_points=80, sigma_px=1.0, fov_deg=60, translation=0.3, max_depth=4, focal_px=800)
    R, t, _, _, _ = refine(inst.f1, inst.f2, inst.R, inst.t, 1.0, kind="squared")
    d, h = deletion_residuals(inst.f1, inst.f2, R, t, 1.0, kind="squared")
    assert abs(h.sum() - 5.0) < 1e-6  # the hat matrix of a 5-parameter fit has trace 5
    for i in (0, 7, 41):
        keep = np.arange(len(inst.f1)) != i
        Ri, ti, _, _, _ = refine(inst.f1[keep], inst.f2[keep], R, t, 1.0, kind="squared")
        loo = abs(residuals(inst.f1[i:i + 1], inst.f2[i:i + 1], Ri, ti)[0])
        assert abs(d[i] - loo) < 0.05 * loo + 1e-7


def test_a_high_leverage_mismatch_is_dropped_and_does_not_fix_t():
    """Dropped, the pose is the one the clean pairs give from the same start; kept, it is not."""
    dropped, err_on, err_off = 0, [], []
    for seed in range(6):
        inst, f1, f2, f, t_wrong = _planted(seed)  # started where the mismatch pulls t, as a consensus would
        on = refine_certified(f1, f2, inst.R, t_wrong, 1.0 / f)
        off = refine_certified(f1, f2, inst.R, t_wrong, 1.0 / f, prune_rounds=0)
        assert off.support[-1]  # the window alone keeps it: it is on the epipolar plane of its own fit
        dropped += int(not on.support[-1])
        clean = refine_certified(inst.f1, inst.f2, inst.R, t_wrong, 1.0 / f)
        err_on.append(direction_error_deg(on.t, clean.t))
        err_off.append(direction_error_deg(off.t, clean.t))
        assert on.support[:-1].mean() > 0.9  # the true pairs stay
    assert dropped == 6
    assert sum(e < 0.01 for e in err_on) >= 3  # a flat cost at 1.5 cm: the refit may change basin
    assert sum(a < b for a, b in zip(err_on, err_off)) >= 5
    assert min(err_off) > 1.0
