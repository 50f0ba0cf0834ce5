"""Camera front-end without ROS: undistortion, matching, bucketing, reference selection, stamp sync."""
import numpy as np
import pytest

from relpose_ros.data import render
from relpose_ros.frontend import matching as mt
from relpose_ros.frontend.camera import CameraModel
from relpose_ros.frontend.images import to_gray8
from relpose_ros.frontend.keyframes import ReferenceSelector, SelectionConfig, median_parallax_deg
from relpose_ros.frontend.pipeline import Extractor, FrontEnd, FrontendConfig, ImageFrame, match_pairs
from relpose_ros.ros.stamp_sync import StampSync


@pytest.mark.parametrize("model", ["plumb_bob", "rational_polynomial", "equidistant"])
def test_bearings_invert_the_forward_model(model):
    cam = render.default_camera(model)
    rng = np.random.default_rng(0)
    # directions up to ~40 deg off-axis, inside the 640x480 image of f = 500 px
    f = np.column_stack([rng.uniform(-0.6, 0.6, 500), rng.uniform(-0.45, 0.45, 500), np.ones(500)])
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    px = cam.project(f * rng.uniform(1, 10, (500, 1)))
    assert np.all((px >= 0) & (px <= [640, 480]))
    back = cam.bearings(px)
    assert np.abs(back - f).max() < 1e-9  # converged undistortion, not OpenCV's 5 fixed iterations
    assert np.allclose(np.linalg.norm(back, axis=1), 1)


def test_keypoints_the_model_cannot_undistort_are_dropped():
    """freiburg1's k1 k2 p1 p2 without its k3 fold over near the corners: those pixels have no
    bearing (NaN, as COLMAP), and the front-end drops their keypoints instead of matching them."""
    K = np.array([[517.3, 0, 319.1], [0, 516.5, 255.8], [0, 0, 1]])
    cam = CameraModel(K, np.array([0.262383, -0.953104, -0.005358, 0.002628]), "plumb_bob", 640, 480)
    f = cam.bearings([[319.1, 255.8], [0.0, 0.0]])
    np.testing.assert_allclose(f[0], [0, 0, 1], atol=1e-12)
    assert np.isnan(f[1:]).all()
    frame = render.render_sequence(1)[0]
    ex = Extractor()
    detected = mt.detect(frame.image, ex._detector).points
    lost = ~np.isfinite(cam.bearings(detected)).all(axis=1)
    assert lost.any()
    view = ex.view(ImageFrame(frame.stamp_ns, frame.image, cam))
    assert len(view.features.points) == len(view.bearings) == len(view.features.sizes) == (~lost).sum()
    assert np.isfinite(view.bearings).all() and len(view.features.descriptors) == len(view.bearings)


def test_camera_model_equality_and_focal():
    a, b = render.default_camera(), render.default_camera()
    assert a == b and hash(a) == hash(b) and a != render.default_camera("equidistant")
    cam = CameraModel(np.array([[400.0, 0, 1], [0, 900.0, 1], [0, 0, 1]]), np.zeros(5))
    assert cam.focal_px == pytest.approx(600.0)
    with pytest.raises(ValueError, match="unknown distortion model"):
        CameraModel(np.eye(3), np.zeros(5), "fov")


def test_to_gray8():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0] = 255  # pure red
    assert to_gray8(rgb, "rgb8")[0, 0] == 76 and to_gray8(rgb, "bgr8")[0, 0] == 29
    m16 = np.array([[0, 1000], [2000, 4000]], np.uint16)
    assert to_gray8(m16, "mono16").tolist() == [[0, 64], [128, 255]]
    with pytest.raises(ValueError):
        to_gray8(np.zeros((2, 2), np.float32), "32FC1")


def test_bucket_keeps_best_per_cell_in_order():
    pts = np.array([[1, 1], [2, 2], [3, 3], [60, 1], [61, 2], [1, 60]], float)
    score = np.array([0.5, 0.1, 0.3, 0.9, 0.2, 0.4])
    keep = mt.bucket(pts, score, 100, 100, 2, 2, per_cell=2)
    assert keep.tolist() == [False, True, True, True, True, True]
    assert mt.bucket(pts, score, 100, 100, 2, 2, per_cell=1).tolist() == [False, True, False, False, True, True]
    assert mt.bucket(pts, score, 100, 100, 2, 2, per_cell=0).all()


@pytest.fixture(scope="module")
def views():
    cam = render.default_camera()
    frames = render.render_sequence(3, cam)
    return cam, frames


def test_mutual_check_and_ratio(views):
    cam, frames = views
    det = mt.make_detector("sift", 1000)
    a, b = (mt.detect(f.image, det) for f in frames[:2])
    both = mt.match(a, b)
    fwd = mt.match(a, b, mutual=False)
    assert len(both) > 300 and len(fwd) >= len(both)
    assert set(map(tuple, both)) <= set(map(tuple, fwd))
    assert len(mt.match(a, b, ratio=0.5)) < len(both)


def test_frontend_every_and_bucketing(views):
    cam, frames = views
    fe = FrontEnd(FrontendConfig(weights="scale"))
    steps = [fe.push(ImageFrame(f.stamp_ns, f.image, cam, "c")) for f in frames]
    assert steps[0].matches is None and all(s.matches is not None for s in steps[1:])
    m = steps[2].matches
    assert m.ref_stamp_ns == frames[1].stamp_ns and m.stamp_ns == frames[2].stamp_ns and m.ref_frame_id == "c"
    assert m.focal_px == pytest.approx(500.0) and np.isclose(np.median(m.weights), 1.0)
    # the bearings are the keypoints' undistorted rays, consistent with the exact ground truth
    T = np.linalg.inv(frames[1].T_wc) @ frames[2].T_wc
    from relpose_ros.data.features import epipolar_error_deg
    err_px = np.radians(epipolar_error_deg(m.f1, m.f2, T[:3, :3], T[:3, 3])) * 500
    assert np.median(err_px) < 0.3
    bucketed = FrontEnd(FrontendConfig(per_cell=5))
    for f in frames[:2]:
        s = bucketed.push(ImageFrame(f.stamp_ns, f.image, cam))
    cells = np.floor(s.matches.points2 / [80, 80]).astype(int)
    _, counts = np.unique(cells, axis=0, return_counts=True)
    assert counts.max() <= 5 and len(counts) > 30
    with pytest.raises(ValueError, match="not after the reference"):
        fe.push(ImageFrame(frames[2].stamp_ns, frames[2].image, cam))


def test_image_size_mismatch_rejected(views):
    cam, frames = views
    with pytest.raises(ValueError, match="image size 320x240 does not match camera_info size 640x480"):
        FrontEnd().push(ImageFrame(0, frames[0].image[:240, :320], cam))


def test_match_pairs_equals_streaming(views):
    cam, frames = views
    cfg = FrontendConfig(selection=SelectionConfig(step=2))
    fe = FrontEnd(cfg)
    streamed = [fe.push(ImageFrame(f.stamp_ns, f.image, cam)).matches for f in frames][2]
    offline = match_pairs(lambda k: ImageFrame(frames[k].stamp_ns, frames[k].image, cam), [(0, 2)], cfg)[0]
    assert np.array_equal(streamed.f1, offline.f1) and np.array_equal(streamed.f2, offline.f2)


def test_keyframe_selection():
    sel = ReferenceSelector(SelectionConfig("keyframe", parallax_deg=2.0, min_matches=3))
    assert sel.reference() is None and sel.update("a") is True and sel.reference() == "a"
    small = np.tile([0.0, 0.0, 1.0], (5, 1))
    tilt = np.tile([np.sin(0.05), 0.0, np.cos(0.05)], (5, 1))  # 2.86 deg
    assert median_parallax_deg(small, tilt) == pytest.approx(np.degrees(0.05))
    assert sel.update("b", small, small) is False and sel.reference() == "a"  # no parallax: keep a
    assert sel.update("c", small, tilt) is True and sel.reference() == "c"  # parallax: new keyframe
    assert sel.update("d", small[:2], small[:2]) is True and sel.reference() == "d"  # lost: new keyframe
    every = ReferenceSelector(SelectionConfig("every", step=2))
    for v in "xyz":
        every.update(v)
    assert every.reference() == "y"
    with pytest.raises(ValueError):
        SelectionConfig("sometimes")


def test_stamp_sync():
    s = StampSync(tolerance_ns=0, timeout_s=1.0, max_pending=3, info_topic="/cam/info")
    assert s.add_image(10, "i10", now=0.0) == ([], [])
    paired, _ = s.add_info(10, "c10", now=0.1)
    assert [(p.stamp_ns, p.image, p.info) for p in paired] == [(10, "i10", "c10")]
    assert s.add_info(20, "c20", now=0.2) == ([], []) and s.add_image(20, "i20", 0.2)[0][0].info == "c20"
    s.add_image(30, "i30", now=0.3)
    _, rej = s.add_info(40, "c40", now=0.4)  # a newer camera_info: 30 can no longer be paired
    assert len(rej) == 1 and rej[0].stamp_ns == 30 and "unsynchronised stamps" in rej[0].reason
    s.add_image(50, "i50", now=0.5)
    assert s.expire(1.0) == [] and "missing camera_info" in s.expire(1.6)[0].reason
    fresh = StampSync(timeout_s=0.5, info_topic="/cam/info")
    fresh.add_image(1, "i", now=0.0)
    assert "nothing received on /cam/info" in fresh.expire(1.0)[0].reason
    tol = StampSync(tolerance_ns=5)
    tol.add_info(103, "c", 0.0)
    assert tol.add_image(100, "i", 0.0)[0][0].info == "c"
