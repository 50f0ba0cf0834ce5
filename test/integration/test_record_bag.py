"""relpose_record_bag: image bags (synthetic, TUM converted, ROS 1) -> matches bags, vs ground truth
and vs relpose_record_tum."""
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1

from relpose_ros.cli import record_bag, record_tum
from relpose_ros.data import render, tum
from relpose_ros.data.bags import read_matches_bag, typestore
from relpose_ros.data.features import epipolar_error_deg, load_gray
from relpose_ros.data.image_bags import (GT_TYPES, IMAGE_TYPE, INFO_TYPE, ImageRecord, gt_message,
                                         image_message, info_message, write_image_bag)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "tum" / "rgbd_dataset_freiburg1_xyz"
TUM_IMAGE, TUM_INFO, TUM_GT = "/camera/rgb/image_color", "/camera/rgb/camera_info", "/mocap/pose"


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """8 rendered frames (rgb8), ground truth as PoseStamped; the frames with their exact poses."""
    path = tmp_path_factory.mktemp("synth") / "images"
    frames = render.write_synthetic_image_bag(path, num_frames=8)
    return path, frames


def _exact(frames, i, j):
    return np.linalg.inv(frames[i].T_wc) @ frames[j].T_wc


def test_synthetic_bag_matches_and_exact_ground_truth(synthetic, tmp_path, capsys):
    path, frames = synthetic
    out = tmp_path / "m"
    assert record_bag.main([str(path), str(out), "--gt-topic", "/camera/ground_truth", "--quiet",
                            "--weights", "scale"]) == 0
    assert "7 pairs from 8 images" in capsys.readouterr().out
    got = read_matches_bag(out)
    assert len(got) == 7
    for k, fr in enumerate(got, 1):
        T = _exact(frames, k - 1, k)
        assert fr.stamp_ns == frames[k].stamp_ns and fr.frame_id == "camera_optical"
        assert np.allclose(fr.R, T[:3, :3], atol=1e-9) and np.allclose(fr.t, T[:3, 3], atol=1e-9)
        err_px = np.radians(epipolar_error_deg(fr.f1, fr.f2, fr.R, fr.t)) * 500
        assert len(fr.f1) > 300 and np.median(err_px) < 0.3 and fr.weights is not None


@pytest.mark.parametrize("kind", ["odometry", "tf"])
def test_ground_truth_sources_and_extrinsic(tmp_path, kind):
    """Body poses T_wb = T_wc inv(T_bc) on an Odometry / TF topic + --camera-in-body recover T_12."""
    cam = render.default_camera()
    frames = render.render_sequence(3, cam)
    T_bc = np.eye(4)
    T_bc[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0.0]])  # optical frame in a REP-103 body
    T_bc[:3, 3] = [0.1, -0.05, 0.2]
    from scipy.spatial.transform import Rotation
    q = Rotation.from_matrix(T_bc[:3, :3]).as_quat()
    poses = [(f.stamp_ns + d, f.T_wc @ np.linalg.inv(T_bc)) for f in frames for d in (-10**7, 10**7)]
    write_image_bag(tmp_path / "in", [ImageRecord(f.stamp_ns, f.image, "mono8") for f in frames],
                    (cam.K, cam.D, cam.model, cam.width, cam.height), poses, gt_kind=kind)
    # the body moves between the two poses around each frame: interpolation is exercised, and
    # linear translation between f.T_wc +- 10 ms equals f.T_wc only to the curvature of the path
    args = [str(tmp_path / "in"), str(tmp_path / "out"), "--gt-topic", "/camera/ground_truth", "--quiet",
            "--camera-in-body", *map(str, T_bc[:3, 3]), *map(str, q)]
    if kind == "tf":
        args += ["--gt-parent", "world", "--gt-child", "camera_optical"]
    assert record_bag.main(args) == 0
    got = read_matches_bag(tmp_path / "out")
    for k, fr in enumerate(got, 1):
        T = _exact(frames, k - 1, k)
        assert np.allclose(fr.R, T[:3, :3], atol=1e-9) and np.allclose(fr.t, T[:3, 3], atol=1e-9)


def test_tf_needs_frames(tmp_path, capsys):
    cam = render.default_camera()
    f = render.render_sequence(2, cam)
    write_image_bag(tmp_path / "in", [ImageRecord(x.stamp_ns, x.image, "mono8") for x in f],
                    (cam.K, cam.D, cam.model, cam.width, cam.height), [(x.stamp_ns, x.T_wc) for x in f],
                    gt_kind="tf")
    assert record_bag.main([str(tmp_path / "in"), str(tmp_path / "o"), "--gt-topic", "/camera/ground_truth",
                            "--quiet"]) == 2
    assert "give the parent and child frame ids" in capsys.readouterr().err


# ----------------------------------------------------------------------------- TUM, both recorders
@pytest.fixture(scope="module")
def tum_bag(tmp_path_factory):
    """Test fixture: the shared fr1_xyz folder converted to a rosbag2 image bag (mono8 images as
    relpose_record_tum reads them, the freiburg1 CameraInfo, groundtruth.txt as PoseStamped)."""
    assert DATA.is_dir(), f"test data missing: {DATA}"  # must fail, not skip
    cam = tum.CAMERAS["freiburg1"]
    rows = [ln.split() for ln in (DATA / "rgb.txt").read_text().splitlines() if ln.strip() and ln[0] != "#"]
    records = [ImageRecord(tum.stamp_ns(float(s)), load_gray(DATA / name), "mono8") for s, name in rows]
    gt = np.loadtxt(DATA / "groundtruth.txt", comments="#")
    poses = []
    for r in gt:
        T = np.eye(4)
        from scipy.spatial.transform import Rotation
        T[:3, :3], T[:3, 3] = Rotation.from_quat(r[4:8]).as_matrix(), r[1:4]
        poses.append((tum.stamp_ns(r[0]), T))
    path = tmp_path_factory.mktemp("tum") / "fr1_xyz_images"
    write_image_bag(path, records, (cam.K, np.array(cam.dist), "plumb_bob", 640, 480), poses,
                    image_topic=TUM_IMAGE, info_topic=TUM_INFO, gt_topic=TUM_GT, frame_id="camera_optical")
    return path


def test_record_bag_equals_record_tum(tum_bag, tmp_path):
    a, b = tmp_path / "tum", tmp_path / "bag"
    assert record_tum.main([str(DATA), str(a), "--step", "5", "--quiet", "--weights", "scale"]) == 0
    assert record_bag.main([str(tum_bag), str(b), "--image-topic", TUM_IMAGE, "--camera-info-topic", TUM_INFO,
                            "--gt-topic", TUM_GT, "--step", "5", "--quiet", "--weights", "scale"]) == 0
    ref, got = read_matches_bag(a), read_matches_bag(b)
    assert len(got) == len(ref) == 32
    for x, y in zip(ref, got):
        assert x.stamp_ns == y.stamp_ns and x.frame_id == y.frame_id
        assert len(x.f1) == len(y.f1) > 50
        assert np.abs(x.f1 - y.f1).max() <= 1e-12 and np.abs(x.f2 - y.f2).max() <= 1e-12
        assert np.abs(x.weights - y.weights).max() <= 1e-12
        assert np.allclose(x.R, y.R, atol=1e-6) and np.allclose(x.t, y.t, atol=1e-6)


def test_record_bag_gt_filter_equals_record_tum(tum_bag, tmp_path):
    a, b = tmp_path / "tum", tmp_path / "bag"
    common = ["--step", "3", "--max-pairs", "4", "--gt-filter", "0.3", "--quiet"]
    assert record_tum.main([str(DATA), str(a), *common]) == 0
    assert record_bag.main([str(tum_bag), str(b), "--image-topic", TUM_IMAGE, "--camera-info-topic", TUM_INFO,
                            "--gt-topic", TUM_GT, *common]) == 0
    ref, got = read_matches_bag(a), read_matches_bag(b)
    assert len(ref) == len(got) == 4
    assert all(len(x.f1) == len(y.f1) and np.abs(x.f1 - y.f1).max() <= 1e-12 for x, y in zip(ref, got))


# ---------------------------------------------------------------------------------------- ROS 1
def test_ros1_bag(tmp_path):
    cam = render.default_camera()
    frames = render.render_sequence(3, cam)
    ts = typestore()
    path = tmp_path / "images.bag"
    with Writer1(path) as w:
        ci = w.add_connection("/cam/image", IMAGE_TYPE, typestore=ts)
        cc = w.add_connection("/cam/info", INFO_TYPE, typestore=ts)
        cg = w.add_connection("/gt", GT_TYPES["pose"], typestore=ts)
        for f in frames:
            img = image_message(ts, ImageRecord(f.stamp_ns, render.encode_gray(f.image, "bgr8"), "bgr8"), "cam")
            w.write(ci, f.stamp_ns, ts.serialize_ros1(img, IMAGE_TYPE))
            info = info_message(ts, f.stamp_ns, "cam", (cam.K, cam.D, cam.model, cam.width, cam.height))
            w.write(cc, f.stamp_ns, ts.serialize_ros1(info, INFO_TYPE))
            w.write(cg, f.stamp_ns, ts.serialize_ros1(gt_message(ts, "pose", f.stamp_ns, f.T_wc, "world", "cam"),
                                                      GT_TYPES["pose"]))
    out = tmp_path / "m"
    assert record_bag.main([str(path), str(out), "--image-topic", "/cam/image", "--camera-info-topic", "/cam/info",
                            "--gt-topic", "/gt", "--quiet"]) == 0
    got = read_matches_bag(out)
    assert len(got) == 2 and got[0].frame_id == "cam" and len(got[0].f1) > 300
    assert np.allclose(got[1].R, _exact(frames, 1, 2)[:3, :3], atol=1e-9)


# ------------------------------------------------------------------------------------ bad input
def test_existing_output_refused_up_front_unless_force(synthetic, tmp_path, capsys):
    path, _ = synthetic
    out = tmp_path / "m"
    out.mkdir()
    (out / "metadata.yaml").write_text("old")
    assert record_bag.main([str(path), str(out), "--quiet"]) == 2
    assert "exists already (pass --force" in capsys.readouterr().err
    assert record_bag.main([str(path), str(out), "--quiet", "--force", "--max-pairs", "1"]) == 0
    assert len(read_matches_bag(out)) == 1
    other = tmp_path / "notabag"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    assert record_bag.main([str(path), str(other), "--quiet", "--force"]) == 2
    assert (other / "keep.txt").exists() and "not a bag folder" in capsys.readouterr().err


@pytest.mark.parametrize("args, reason", [
    (["--image-topic", "/nope"], "has no topic /nope"),
    (["--camera-info-topic", "/camera/image_raw"],
     "has type sensor_msgs/msg/Image, expected sensor_msgs/msg/CameraInfo"),
    (["--gt-topic", "/camera/camera_info"], "has type sensor_msgs/msg/CameraInfo"),
    (["--gt-filter", "0.5"], "--gt-filter needs --gt-topic"),
])
def test_bad_input_one_line(synthetic, tmp_path, capsys, args, reason):
    path, _ = synthetic
    assert record_bag.main([str(path), str(tmp_path / "o"), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("relpose_record_bag: error:") and reason in err
    assert not (tmp_path / "o").exists()
