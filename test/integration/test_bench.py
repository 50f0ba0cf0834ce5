"""relpose_bench: conventions of the adapters, the --quick run end to end, the real-data path."""
from __future__ import annotations

import csv
import numpy as np
import pytest

from relpose_ros import core
from relpose_ros.bench import cli, methods as M, metrics
from relpose_ros.geometry.so3 import exp_so3
from relpose_ros.data.synthetic import make_instance

TOL = 1e-9
CERTIFIED = "fast" if "fast" in core.METHODS else "sdp"  # the cheapest certifying method available


def test_opencv_to_ours_algebra():
    """OpenCV x2 = Rc x1 + tc -> ours X1 = R X2 + s t."""
    rng = np.random.default_rng(3)
    R = exp_so3(rng.normal(size=3))
    c = rng.normal(size=3)
    Rc, tc = R.T, -R.T @ c  # the same motion in OpenCV's convention
    R2, t2 = M.opencv_to_ours(Rc, tc)
    assert np.allclose(R2, R, atol=1e-12)
    assert np.allclose(t2, c / np.linalg.norm(c), atol=1e-12)
    X2 = rng.normal(size=3)
    assert np.allclose(R2 @ X2 + np.linalg.norm(c) * t2, R @ X2 + c)


@pytest.mark.parametrize("name", list(M.OPENCV_VARIANTS))
def test_opencv_adapter_noise_free(name):
    m = M.build([name])[0]
    for seed in range(3):
        inst = make_instance(seed, num_points=20, sigma_px=0.0)
        out = m.run(inst.f1, inst.f2, None, {"sigma_px": 0.0})
        assert out.R is not None
        assert metrics.rotation_error_deg(out.R, inst.R) < 1e-2  # OpenCV's own accuracy ~1e-3 deg
        assert metrics.direction_error_deg(out.t, inst.t) < 1e-2  # sign included: a flip is 180 deg
        assert metrics.epipolar_cost(inst.f1, inst.f2, out.R, out.t) < 1e-10


def test_nonmin_adapter_noise_free():
    assert M.nonmin_available(), "nonmin-pose missing: scripts/setup.sh installs requirements-bench.txt"
    inst = make_instance(2, num_points=20, sigma_px=0.0)
    for m in M.build(list(M.NONMIN_MODELS)):
        out = m.run(inst.f1, inst.f2)
        assert metrics.rotation_error_deg(out.R, inst.R) < 0.5, m.name
        assert metrics.direction_error_deg(out.t, inst.t) < 1.0, m.name
        assert out.certified is False and out.lower_bound is None  # a rank flag is not a certificate


def test_missing_peer_is_skipped_with_a_note(monkeypatch):
    monkeypatch.setattr(M, "make_nonmin", lambda name: None)
    notes = []
    ms = M.build(["8pt", "C2P", "EssentialZhao"], note=notes.append)
    assert [m.name for m in ms] == ["8pt"]
    assert len(notes) == 1 and "nonmin-pose" in notes[0]
    with pytest.raises(ValueError):
        M.build(["no-such-method"])


def test_metrics_gap_and_errors():
    inst = make_instance(0, num_points=12, sigma_px=0.5)
    R_bad = inst.R @ exp_so3(np.array([0.0, 0.05, 0.0]))
    good = M.MethodOutput(inst.R, inst.t, "certified", True, 0.0)
    bad = M.MethodOutput(R_bad, inst.t, "uncertified")
    rows = metrics.instance_rows(inst.f1, inst.f2, {"a": ("ours", good), "b": ("x", bad)}, inst.R, inst.t)
    a, b = rows
    assert a["gap"] == 0.0 and a["rot_err_opt_deg"] == 0.0
    assert b["gap"] > 0 and abs(b["rot_err_opt_deg"] - np.degrees(0.05)) < 1e-9
    assert a["f_star"] == b["f_star"] == a["cost"]


def _read(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_quick_run_end_to_end(tmp_path):
    names = [CERTIFIED, "8pt", "8pt+eig", "opencv", "opencv-ransac"] + (
        list(M.NONMIN_MODELS) if M.nonmin_available() else [])
    args = ["--out", str(tmp_path), "--quick", "--methods", ",".join(names), "--no-progress"]
    if CERTIFIED == "sdp":  # ~0.4-2 s per solve: keep the smoke run under a minute
        args += ["--instances", "2"]
    assert cli.main(args) == 0  # ~20 s of CPU with sdp (2 instances x 7 settings); wall time is load-bound
    rows = _read(tmp_path / "synthetic.csv")
    assert {r["method"] for r in rows} == set(names)
    for png in ("sweep_sigma_px", "sweep_num_points", "sweep_fov_deg", "sweep_max_t", "timing_vs_N"):
        p = tmp_path / f"{png}.png"
        assert p.is_file() and p.stat().st_size > 1000
    md = (tmp_path / "summary.md").read_text()
    for n in names:
        assert f"| {n} |" in md or f"| {n} (" in md
    cert = [r for r in rows if r["certified"] == "True"]
    assert cert, "no certified instance in the quick run"
    for r in cert:
        assert float(r["gap"]) <= TOL  # certified -> at the certified optimum
        assert float(r["cost"]) - float(r["lower_bound"]) <= max(TOL, 1e-6 * float(r["cost"]))
    for r in rows:  # nothing beats a certified optimum
        if r["f_star"] != "nan" and r["gap"] != "nan":
            assert float(r["gap"]) >= -TOL, r
    # --from-csv redraws the same tables without running anything
    assert cli.main(["--out", str(tmp_path / "redraw"), "--quick", "--from-csv",
                     str(tmp_path / "synthetic.csv")]) == 0
    tables = lambda text: text[text.index("## Synthetic"):]  # noqa: E731
    assert tables((tmp_path / "redraw" / "summary.md").read_text()) == tables(md)


def test_bags_path(tmp_path):
    from relpose_ros.data import bags as bag_io
    from relpose_ros.data.trajectories import synth_frames

    bag = tmp_path / "synth_bag"
    bag_io.write_matches_bag(bag, synth_frames(num_pairs=3, num_points=30, sigma_px=0.5))
    out = tmp_path / "out"
    names = [CERTIFIED, "8pt+eig", "opencv"]
    assert cli.main(["--out", str(out), "--no-synthetic", "--bags", str(bag), "--methods", ",".join(names),
                     "--no-progress"]) == 0
    rows = _read(out / "real.csv")
    assert len(rows) == 3 * len(names)
    assert {r["bag"] for r in rows} == {"synth_bag"}
    for r in rows:
        assert float(r["rot_err_gt_deg"]) < 2.0 and float(r["trans_err_gt_deg"]) < 20.0, r
        if r["f_star"] != "nan":
            assert float(r["gap"]) >= -TOL
    assert (out / "real.png").is_file() and "Real data" in (out / "summary.md").read_text()


def test_unrefined_suffix_publishes_the_certified_optimum():
    """'<method>+ransac+unrefined' is refine=None: the published pose is the certified one; without
    the suffix the published pose is the refinement, which moves on noisy data."""
    inst = make_instance(4, num_points=80, sigma_px=1.0, fov_deg=60, translation=0.3, outlier_ratio=0.2)
    ctx = {"focal_px": 800.0, "threshold_px": 1.0}
    plain, unrefined = M.build([CERTIFIED + "+ransac", CERTIFIED + "+ransac" + M.UNREFINED])
    assert unrefined.name == CERTIFIED + "+ransac+unrefined" and unrefined.family == "ours"
    a, b = plain.run(inst.f1, inst.f2, None, ctx), unrefined.run(inst.f1, inst.f2, None, ctx)
    assert b.certified and b.on_subset
    assert np.array_equal(b.R, b.info["pose_certified"][0]) and np.array_equal(b.t, b.info["pose_certified"][1])
    assert metrics.rotation_error_deg(a.R, b.R) > 1e-4  # the default publishes the refined pose
    with pytest.raises(ValueError):
        M.build(["nope+unrefined"])


def test_cli_rejects_unknown_names(tmp_path, capsys):
    assert cli.main(["--out", str(tmp_path), "--methods", "nope", "--quick"]) == 2
    assert cli.main(["--out", str(tmp_path), "--sweeps", "nope", "--quick"]) == 2
    assert "unknown" in capsys.readouterr().err


def test_pose_auc_protocol():
    assert metrics.pose_auc([0.0, 0.0]) == [1.0, 1.0, 1.0]
    assert metrics.pose_auc([float("inf")] * 2 + [0.0] * 2) == [0.5, 0.5, 0.5]  # failures are misses
    assert metrics.pose_auc([10.0]) == [0.0, 0.0, 0.75]
    assert np.isnan(metrics.pose_auc([float("nan")])[0])  # no ground truth: nothing to score
    a5 = metrics.pose_auc([1.0, 2.0, 3.0, 30.0])[0]
    assert 0.0 < a5 < 0.75


def test_poselib_adapter_noise_free():
    assert M.poselib_available(), "poselib missing: scripts/setup.sh installs requirements-bench.txt"
    m = M.build(["poselib"])[0]
    for seed in range(3):
        inst = make_instance(seed, num_points=40, sigma_px=0.0, fov_deg=60, translation=0.5, max_depth=4)
        out = m.run(inst.f1, inst.f2, None, {"focal_px": 800.0, "threshold_px": 1.0})
        assert out.info["threshold"] == 1.0 / 800.0
        assert metrics.rotation_error_deg(out.R, inst.R) < 1e-3
        assert metrics.direction_error_deg(out.t, inst.t) < 1e-2  # sign included
        assert out.n_used == 40


def test_accuracy_grid_end_to_end(tmp_path, monkeypatch):
    from relpose_ros.bench import sweeps

    monkeypatch.setitem(sweeps.ACCURACY_GRIDS, "baseline", [{"translation": 0.5, "outlier_ratio": 0.3}])
    monkeypatch.setitem(sweeps.ACCURACY_GRIDS, "narrow_fov", [{"fov_deg": 30.0, "focal_px": 1500.0}])
    names = [CERTIFIED + "+ransac", "poselib"]
    assert cli.main(["--out", str(tmp_path), "--accuracy", "--instances", "2", "--methods", ",".join(names),
                     "--no-progress"]) == 0
    rows = _read(tmp_path / "accuracy.csv")
    assert len(rows) == 2 * 2 * len(names)
    assert {r["grid"] for r in rows} == {"baseline", "narrow_fov"}
    assert all(float(r["pose_err_deg"]) == max(float(r["rot_err_gt_deg"]), float(r["trans_err_gt_deg"]))
               for r in rows)
    assert {r["focal_px"] for r in rows if r["grid"] == "narrow_fov"} == {"1500.0"}
    for png in ("accuracy_baseline", "accuracy_narrow_fov"):
        assert (tmp_path / f"{png}.png").stat().st_size > 1000
    md = (tmp_path / "summary.md").read_text()
    assert "## Accuracy: baseline" in md and "AUC@5" in md and "| T=0.5 m, 30% out | poselib |" in md


def test_accuracy_threshold_sweep_end_to_end(tmp_path, monkeypatch):
    from relpose_ros.bench import sweeps

    monkeypatch.setitem(sweeps.ACCURACY_GRIDS, "baseline", [{"translation": 0.5, "outlier_ratio": 0.0},
                                                            {"translation": 1.0, "outlier_ratio": 0.3}])
    names = [CERTIFIED + "+ransac", "poselib"]
    assert cli.main(["--out", str(tmp_path), "--accuracy", "baseline", "--instances", "2", "--methods",
                     ",".join(names), "--threshold-px", "1", "3", "--no-progress"]) == 0
    rows = _read(tmp_path / "accuracy.csv")
    assert len(rows) == 2 * 2 * 2 * len(names)  # cells x instances x thresholds x methods
    assert {(r["method"], r["threshold_px"]) for r in rows} == {(m, t) for m in names for t in ("1.0", "3.0")}
    for png in ("accuracy_baseline", "accuracy_baseline_best"):
        assert (tmp_path / f"{png}.png").stat().st_size > 1000
    md = (tmp_path / "summary.md").read_text()
    assert "| T=0.5 m, 0% out | poselib @ 3 px |" in md and "| T=1 m, 30% out | poselib @ 1 px |" in md
    assert "### baseline: threshold choice" in md and "### baseline: each method at its best threshold" in md
    best = md.split("each method at its best threshold")[1]
    assert sum(f"| T=0.5 m, 0% out | {m} @ " in best for m in names) == 2  # one threshold per method
    assert cli.main(["--out", str(tmp_path / "redraw"), "--from-csv", str(tmp_path / "accuracy.csv"),
                     "--no-progress"]) == 0
    assert (tmp_path / "redraw" / "accuracy_baseline_best.png").stat().st_size > 1000


def test_several_thresholds_need_accuracy(tmp_path, capsys):
    assert cli.main(["--out", str(tmp_path), "--quick", "--threshold-px", "1", "2", "--no-progress"]) == 2
    assert "need --accuracy" in capsys.readouterr().err


def test_inlier_swap_rows_and_markdown(monkeypatch):
    from relpose_ros.bench import inlier_swap, sweeps

    monkeypatch.setitem(sweeps.ACCURACY_GRIDS, "baseline", [{"translation": 1.0, "outlier_ratio": 0.3}])
    rows = inlier_swap.run(["baseline"], 2, ours_px=1.0, poselib_px=3.0, progress=False)
    assert len(rows) == 2 * len(inlier_swap.SETS) * len(inlier_swap.VARIANTS)
    by = {(r["instance"], r["set"], r["variant"]): r for r in rows}
    for k in range(2):
        assert by[(k, "poselib", "full")]["recall"] > 0.9 and by[(k, "poselib", "full")]["outliers_in"] <= 3
        # res.inliers is |e| <= 1 px: about 68 % of the inliers at sigma 1 px; the support (3 px) keeps ~all
        assert by[(k, "ours", "full")]["n"] < by[(k, "ours support", "full")]["n"]
        assert by[(k, "ours support", "full")]["recall"] > 0.9
        # the two least-squares Sampson refinements agree on the same pairs (angular vs image-plane metric)
        for s in inlier_swap.SETS:
            assert abs(by[(k, s, "ours LS")]["rot"] - by[(k, s, "PoseLib LS")]["rot"]) < 0.05
        assert by[(k, "ours", "full")]["rot"] < 1.0 and by[(k, "poselib", "full")]["rot"] < 1.0
    md = inlier_swap.markdown(rows, 1.0, 3.0)
    assert "| T=1 m, 30% out | ours support |" in md and "ours lower in" in md
