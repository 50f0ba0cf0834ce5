"""TUM recorder: sequence reading, ground truth, cameras, recorded bag vs. the recorder's inputs."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from relpose_ros.data import features as ft
from relpose_ros.data import tum
from relpose_ros.data.bags import GT_TOPIC, MATCHES_TOPIC, read_matches_bag, typestore
from relpose_ros.cli import record_tum

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "tum" / "rgbd_dataset_freiburg1_xyz"


@pytest.fixture(scope="module")
def seq():
    assert DATA.is_dir(), f"test data missing: {DATA}"  # must fail, not skip
    return tum.load_sequence(DATA)


def test_sequence_and_ground_truth(seq):
    assert len(seq.stamps) == 37 and all(p.is_file() for p in seq.images)
    gt = np.loadtxt(DATA / "groundtruth.txt", comments="#")
    T = tum.interpolate_poses(gt, gt[100:101, 0])[0]  # at a row: that row exactly
    assert np.allclose(T[:3, 3], gt[100, 1:4])
    T02 = seq.relative_pose(0, 2)
    assert np.allclose(T02, seq.relative_pose(0, 1) @ seq.relative_pose(1, 2))
    assert 0.005 < np.linalg.norm(T02[:3, 3]) < 0.05  # ~1.1 cm per frame


def test_cameras(tmp_path):
    assert tum.camera_for(DATA).name == "freiburg1"
    assert tum.camera_for("x", "freiburg3").dist == (0.0,) * 5
    assert tum.camera_for("rgbd_dataset_fr2_desk").name == "freiburg2"
    assert tum.camera_for("x", intrinsics=[500, 500, 320, 240]).fx == 500
    with pytest.raises(tum.TumError):
        tum.camera_for(tmp_path / "my_sequence")


def test_bearings_undistort():
    cam = tum.CAMERAS["freiburg1"]
    f = ft.bearings(np.array([[cam.cx, cam.cy], [10.0, 20.0]]), cam.K, cam.dist)
    assert np.allclose(np.linalg.norm(f, axis=1), 1) and np.allclose(f[0], [0, 0, 1], atol=1e-3)


def test_record_matches_recorder_inputs(seq, tmp_path):
    bag = tmp_path / "fr1"
    assert record_tum.main([str(DATA), str(bag), "--step", "5", "--max-pairs", "2", "--quiet",
                            "--gt-filter", "0.5"]) == 0
    pairs = tum.frame_pairs(len(seq.stamps), 5, max_pairs=2)
    expected = tum.match_pairs(seq, tum.CAMERAS["freiburg1"], pairs, gt_filter_deg=0.5)
    ts = typestore()
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            MATCHES_TOPIC: "sensor_msgs/msg/PointCloud2", GT_TOPIC: "geometry_msgs/msg/PoseStamped"}
        msgs = [(c.topic, t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    clouds = [(t, m) for topic, t, m in msgs if topic == MATCHES_TOPIC]
    poses = [m for topic, _, m in msgs if topic == GT_TOPIC]
    assert len(clouds) == len(poses) == 2
    for (i, j), exp, (t_bag, cloud), pose in zip(pairs, expected, clouds, poses):
        stamp = cloud.header.stamp.sec * 10**9 + cloud.header.stamp.nanosec
        assert stamp == t_bag == tum.stamp_ns(seq.stamps[j]) == exp.stamp_ns
        assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == (cloud.header.stamp.sec,
                                                                      cloud.header.stamp.nanosec)
        assert cloud.header.frame_id == "camera_optical" and cloud.height == 1
        assert [f.name for f in cloud.fields] == ["b1x", "b1y", "b1z", "b2x", "b2y", "b2z", "focal_px"]
        assert all(f.datatype == 8 for f in cloud.fields) and cloud.point_step == 56
        data = np.frombuffer(cloud.data.tobytes(), "<f8").reshape(-1, 7)
        fr1 = tum.CAMERAS["freiburg1"]
        assert np.all(data[:, 6] == np.sqrt(fr1.fx * fr1.fy))  # the pixel thresholds' focal length
        assert cloud.width == len(exp.f1) > 50
        assert np.array_equal(data[:, :3], exp.f1) and np.array_equal(data[:, 3:6], exp.f2)
        T = seq.relative_pose(i, j)
        p = pose.pose.position
        assert np.allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-12)
        assert np.all(ft.epipolar_error_deg(exp.f1, exp.f2, T[:3, :3], T[:3, 3]) <= 0.5)
    back = read_matches_bag(bag)
    assert np.allclose(back[0].R, expected[0].R, atol=1e-9) and back[0].weights is None
    assert back[0].focal_px == pytest.approx(np.sqrt(fr1.fx * fr1.fy))


def _sequence_copy(tmp_path, name, skip=(), bad_image=False):
    """A sequence folder of symlinks to the real data (never copied into the repo)."""
    d = tmp_path / name
    d.mkdir()
    for entry in ("rgb.txt", "groundtruth.txt", "rgb"):
        if entry not in skip:
            (d / entry).symlink_to(DATA / entry)
    if bad_image:
        (d / "rgb.txt").unlink()
        first = [ln for ln in (DATA / "rgb.txt").read_text().splitlines() if not ln.startswith("#")]
        (d / "broken.png").write_bytes(b"not a png")
        (d / "rgb.txt").write_text("\n".join([first[0].split()[0] + " broken.png"] + first[1:8]) + "\n")
    return d


@pytest.mark.parametrize("case", ["no_gt", "bad_image", "unknown_camera", "missing"])
def test_bad_input_one_line(tmp_path, capsys, case):
    seq_dir = {
        "no_gt": lambda: _sequence_copy(tmp_path, "rgbd_dataset_freiburg1_x", skip=("groundtruth.txt",)),
        "bad_image": lambda: _sequence_copy(tmp_path, "rgbd_dataset_freiburg1_x", bad_image=True),
        "unknown_camera": lambda: _sequence_copy(tmp_path, "my_recording"),
        "missing": lambda: tmp_path / "nowhere",
    }[case]()
    code = record_tum.main([str(seq_dir), str(tmp_path / "out"), "--step", "1", "--max-pairs", "1",
                            "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("relpose_record_tum: error:")
    assert not (tmp_path / "out").exists()


def test_bad_input_subprocess_no_traceback(tmp_path):
    d = _sequence_copy(tmp_path, "rgbd_dataset_freiburg1_x", skip=("groundtruth.txt",))
    p = subprocess.run([sys.executable, "-m", "relpose_ros.cli.record_tum", str(d), str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "groundtruth.txt" in p.stderr


def test_matches_have_unique_locations(seq):
    fr = tum.match_pairs(seq, tum.CAMERAS["freiburg1"], [(0, 3)])[0]
    assert len(np.unique(fr.f1.round(9), axis=0)) == len(fr.f1) > 100
    assert len(np.unique(fr.f2.round(9), axis=0)) == len(fr.f2)


def test_scale_weights_inverse_variance():
    s1, s2 = np.array([2.0, 2.0, 4.0, 8.0, 9.0]), np.array([2.0, 4.0, 4.0, 8.0, 20.0])
    w = ft.scale_weights(s1, s2)
    v = s1**2 + s2**2
    assert np.isclose(np.median(w), 1.0) and np.allclose(w * v, w[0] * v[0])  # w ~ 1 / (s1^2 + s2^2)
    assert np.all(np.diff(w) < 0)  # larger keypoints -> smaller weights
    assert ft.scale_weights(np.zeros(0), np.zeros(0)).size == 0
    with pytest.raises(ft.FeatureError):
        ft.scale_weights(np.array([np.nan, 2.0]), np.array([2.0, 2.0]))


def test_detect_keeps_keypoint_sizes(seq):
    feats = ft.detect(ft.load_gray(seq.images[0]), ft.make_detector("sift", 500))
    assert feats.sizes is not None and feats.sizes.shape == (len(feats.points),)
    assert len(feats.points) > 100 and np.all(feats.sizes > 0) and np.ptp(feats.sizes) > 1.0


def test_record_scale_weights(seq, tmp_path):
    bag = tmp_path / "fr1w"
    assert record_tum.main([str(DATA), str(bag), "--step", "5", "--max-pairs", "1", "--quiet",
                            "--weights", "scale"]) == 0
    plain = tum.match_pairs(seq, tum.CAMERAS["freiburg1"], [(0, 5)])[0]
    exp = tum.match_pairs(seq, tum.CAMERAS["freiburg1"], [(0, 5)], weights="scale")[0]
    assert plain.weights is None and np.array_equal(plain.f1, exp.f1) and np.array_equal(plain.f2, exp.f2)
    # recompute from the detector: weight of each match = median-normalized 1 / (s1^2 + s2^2)
    det = ft.make_detector("sift", 2000)
    a, b = (ft.detect(ft.load_gray(seq.images[k]), det) for k in (0, 5))
    idx = ft.unique_locations(a, b, ft.match(a, b))
    assert np.allclose(exp.weights, ft.scale_weights(a.sizes[idx[:, 0]], b.sizes[idx[:, 1]]))
    assert np.ptp(exp.weights) > 1.0  # the sizes differ: not a constant field
    back = read_matches_bag(bag)[0]
    assert np.allclose(back.weights, exp.weights) and np.array_equal(back.f1, exp.f1)
    with pytest.raises(tum.TumError):
        tum.match_pairs(seq, tum.CAMERAS["freiburg1"], [(0, 5)], weights="bogus")
