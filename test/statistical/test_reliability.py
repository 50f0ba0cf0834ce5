"""Labels a SLAM stack can trust: planar twisted pairs are ambiguous, random bearings have no
consensus, heavy outliers never certify a wrong pose. Seeded."""
import numpy as np
import pytest

from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.data.synthetic import make_instance, random_unit
from relpose_ros.geometry.so3 import direction_angle_deg, rotation_angle_deg
from relpose_ros.robust.support import log10_nfa


def test_planar_scenes_are_ambiguous_not_certified_wrong():
    statuses = []
    for seed in range(12):
        inst = make_instance(seed, 100, 0.5, planar=True)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac")
        statuses.append(res.status)
        if res.status == "certified":
            assert rotation_angle_deg(res.R, inst.R) < 1.0
        if res.status == "ambiguous":  # the pose and its alternatives: distinct, the truth among them
            assert not res.certified and len(res.alternatives) >= 1
            # the twisted pair differs in rotation; a second basin of the refined pose may differ in t only
            assert all(rotation_angle_deg(R2, res.R) >= 1.0 or direction_angle_deg(t2, res.t) >= 1.0
                       for R2, t2 in res.alternatives)
            errors = [rotation_angle_deg(Rk, inst.R) for Rk, _ in [(res.R, res.t), *res.alternatives]]
            assert min(errors) < 1.0, errors
            assert verify_certificate(inst.f1, inst.f2, res) == pytest.approx(res.lower_bound, abs=1e-12)
    assert statuses.count("ambiguous") >= 9, statuses


SCENE = dict(fov_deg=60, min_depth=1, max_depth=4)  # 1 px noise at f = 800 px, the threshold 1 px too


@pytest.mark.parametrize("outliers", [0.0, 0.3])
def test_planar_at_noise_level_threshold_is_never_certified_wrong(outliers):
    """A threshold at the noise level keeps only the pairs with small residuals; the degeneracy tests
    must still see the plane (consensus taken at the noise-scale window, mismatches set aside)."""
    statuses = []
    for seed in range(8):
        inst = make_instance(seed, 100, 1.0, translation=0.2, planar=True, outlier_ratio=outliers, **SCENE)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0, threshold_px=1.0)
        statuses.append(res.status)
        if res.status == "certified":
            assert rotation_angle_deg(res.R, inst.R) < 1.0
    assert statuses.count("ambiguous") >= 6, statuses


@pytest.mark.parametrize("outliers", [0.0, 0.3])
def test_pure_rotation_at_noise_level_threshold_is_flagged(outliers):
    flagged = 0
    for seed in range(8):
        inst = make_instance(seed, 100, 1.0, translation=0.0, outlier_ratio=outliers, **SCENE)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0, threshold_px=1.0)
        flagged += res.status == "pure_rotation"
        assert res.status != "certified" or rotation_angle_deg(res.R, inst.R) < 1.0
    assert flagged >= (7 if outliers == 0 else 5)  # 40/40 and 33/40 over 40 seeds (docs/robust.md)


def test_generic_motion_at_noise_level_threshold_stays_certified():
    for seed in range(6):
        inst = make_instance(seed, 100, 1.0, translation=0.2, outlier_ratio=0.3, **SCENE)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac", focal_px=800.0, threshold_px=1.0)
        assert res.status == "certified" and rotation_angle_deg(res.R, inst.R) < 1.0


@pytest.mark.parametrize("n", [100, 600])
def test_random_bearings_have_no_consensus(n):
    rng = np.random.default_rng(n)
    for _ in range(4):
        res = solve_relative_pose(random_unit(rng, n), random_unit(rng, n), robust="ransac")
        assert res.status == "no_consensus" and not res.certified
        assert res.info["support_log10_nfa"] > -3


def test_heavy_outliers_never_certify_a_wrong_pose():
    for seed in range(8):
        inst = make_instance(seed, 200, 0.5, outlier_ratio=0.9)
        res = solve_relative_pose(inst.f1, inst.f2, robust="ransac")
        if res.certified:
            assert rotation_angle_deg(res.R, inst.R) < 5.0


def test_nfa_grows_with_chance_and_tests():
    assert log10_nfa(40, 200, 0.01, 1e4) < -20  # 40 inliers where 2 are expected: meaningful
    assert log10_nfa(12, 200, 0.05, 1e4) > 0  # about what chance gives
    assert log10_nfa(20, 200, 0.02, 1e6) > log10_nfa(20, 200, 0.02, 1e3)
    assert log10_nfa(20, 200, 0.04, 1e4) > log10_nfa(20, 200, 0.02, 1e4)
