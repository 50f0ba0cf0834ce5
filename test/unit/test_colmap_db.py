"""COLMAP database encoding: pair ids, blobs, cameras; our sqlite3 reader/writer against pycolmap's."""
import sqlite3

import numpy as np
import pycolmap
import pytest
from scipy.spatial.transform import Rotation

from relpose_ros.batch import colmap_db as cdb
from relpose_ros.batch.camera_models import MODEL_IDS, ColmapCamera

MODELS = {
    "SIMPLE_PINHOLE": (500.0, 320.0, 240.0),
    "PINHOLE": (500.0, 505.0, 321.0, 239.0),
    "SIMPLE_RADIAL": (500.0, 320.0, 240.0, 0.1),
    "RADIAL": (500.0, 320.0, 240.0, 0.1, -0.05),
    "OPENCV": (517.3, 516.5, 319.1, 255.8, 0.262383, -0.953104, -0.005358, 0.002628),
    "FULL_OPENCV": (500.0, 501.0, 320.0, 240.0, 0.1, -0.05, 1e-3, 2e-3, 0.01, 0.02, -0.01, 0.005),
    "OPENCV_FISHEYE": (300.0, 301.0, 320.0, 240.0, 0.1, -0.02, 0.01, -0.003),
}


def test_pair_id_encoding_round_trip():
    assert cdb.pair_id(1, 2) == cdb.MAX_NUM_IMAGES + 2 == cdb.pair_id(2, 1)
    for a, b in [(1, 2), (7, 3), (0, cdb.MAX_NUM_IMAGES - 1), (123456, 654321)]:
        assert cdb.image_ids(cdb.pair_id(a, b)) == (min(a, b), max(a, b))
    for bad in [(3, 3), (-1, 2), (1, cdb.MAX_NUM_IMAGES)]:
        with pytest.raises(ValueError):
            cdb.pair_id(*bad)


def test_blob_round_trip_and_shape_check():
    a = np.arange(12, dtype=np.uint32).reshape(6, 2)
    np.testing.assert_array_equal(cdb.blob_to_array(cdb.array_to_blob(a, np.uint32), np.uint32, (6, 2)), a)
    assert cdb.blob_to_array(None, np.uint32, (0, 2)).shape == (0, 2)
    with pytest.raises(cdb.ColmapError):
        cdb.blob_to_array(cdb.array_to_blob(a, np.uint32), np.uint32, (5, 2))


def _our_database(path):
    conn = sqlite3.connect(str(path))
    with conn:
        cdb.create_tables(conn)
        cam = cdb.write_camera(conn, MODEL_IDS["OPENCV"], 640, 480, MODELS["OPENCV"])
        ids = [cdb.write_image(conn, f"im{k}.png", cam) for k in range(3)]
        rng = np.random.default_rng(1)
        kps = {i: rng.uniform(0, 600, (20, 2)).astype(np.float32) for i in ids}
        for i, kp in kps.items():
            cdb.write_keypoints(conn, i, kp)
        m = rng.integers(0, 20, (15, 2)).astype(np.uint32)
        cdb.write_matches(conn, ids[2], ids[0], m)  # reversed order: stored swapped
    conn.close()
    return ids, kps, m


def test_our_writer_read_by_pycolmap(tmp_path):
    ids, kps, m = _our_database(tmp_path / "db.db")
    db = pycolmap.Database.open(str(tmp_path / "db.db"))
    try:
        cam = db.read_camera(1)
        assert cam.model.name == "OPENCV"
        np.testing.assert_allclose(cam.params, MODELS["OPENCV"])
        np.testing.assert_array_equal(db.read_keypoints(ids[1])[:, :2], kps[ids[1]])
        np.testing.assert_array_equal(db.read_matches(ids[2], ids[0]), m)
        np.testing.assert_array_equal(db.read_matches(ids[0], ids[2]), m[:, ::-1])
    finally:
        db.close()


def test_pycolmap_writer_read_by_us(tmp_path):
    path = str(tmp_path / "db.db")
    db = pycolmap.Database.open(path)
    cid = db.write_camera(pycolmap.Camera(model="RADIAL", width=640, height=480, params=list(MODELS["RADIAL"])))
    ids = [db.write_image(pycolmap.Image(name=f"v{k}.png", camera_id=cid)) for k in range(3)]
    kp = np.random.default_rng(2).uniform(0, 600, (12, 2)).astype(np.float32)
    db.write_keypoints(ids[1], kp)
    m = np.array([[0, 5], [3, 1], [11, 2]], dtype=np.uint32)
    db.write_matches(ids[2], ids[1], m)
    db.close()
    with cdb.ColmapDatabase(path) as ours:
        assert ours.cameras[cid].model_name == "RADIAL"
        assert ours.name_of(ids[2]) == "v2.png"
        np.testing.assert_array_equal(ours.keypoints(ids[1]), kp.astype(float))
        (pid, n), = ours.pair_counts()
        assert cdb.image_ids(pid) == (ids[1], ids[2]) and n == 3
        (_, rows), = ours.matches(pid, pid)
        np.testing.assert_array_equal(rows, m[:, ::-1])  # (idx in image_id1, idx in image_id2)


def test_two_view_geometry_rows_read_by_pycolmap(tmp_path):
    ids, _, m = _our_database(tmp_path / "db.db")
    R = Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix()
    t = np.array([0.6, 0.0, 0.8])
    K = ColmapCamera(1, MODEL_IDS["OPENCV"], 640, 480, MODELS["OPENCV"]).K
    geo = cdb.two_view_from_pose(R, t, K, K)
    conn = sqlite3.connect(str(tmp_path / "db.db"))
    with conn:
        cdb.write_two_view_geometry(conn, cdb.pair_id(ids[0], ids[2]), m[:4, ::-1], cdb.CONFIGS["CALIBRATED"], **geo)
    conn.close()
    db = pycolmap.Database.open(str(tmp_path / "db.db"))
    try:
        tvg = db.read_two_view_geometry(ids[0], ids[2])
    finally:
        db.close()
    assert tvg.config == pycolmap.TwoViewGeometryConfiguration.CALIBRATED
    np.testing.assert_array_equal(tvg.inlier_matches, m[:4, ::-1])
    np.testing.assert_allclose(tvg.E, geo["E"])
    np.testing.assert_allclose(tvg.cam2_from_cam1.rotation.matrix(), R.T, atol=1e-12)
    np.testing.assert_allclose(tvg.cam2_from_cam1.translation, -R.T @ t, atol=1e-12)
    # epipolar constraint in COLMAP's convention: x2^T E x1 = 0 for X2 = R_c X1 + t_c
    X1 = np.array([0.3, -0.2, 4.0])
    X2 = R.T @ (X1 - t)
    assert abs(X2 @ geo["E"] @ X1) < 1e-12


@pytest.mark.parametrize("name", sorted(MODELS))
def test_bearings_match_pycolmap(name):
    px = np.random.default_rng(3).uniform([0, 0], [640, 480], (300, 2))
    ours = ColmapCamera(1, MODEL_IDS[name], 640, 480, MODELS[name]).bearings(px)
    xy = pycolmap.Camera(model=name, width=640, height=480, params=list(MODELS[name])).cam_from_img(px)
    ref = np.column_stack([xy, np.ones(len(xy))])
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    ok = np.isfinite(ref).all(axis=1)
    assert ok.sum() > 250
    np.testing.assert_allclose(ours[ok], ref[ok], atol=1e-9)


def test_unsupported_camera_model_is_a_clear_error():
    with pytest.raises(ValueError, match="unsupported COLMAP camera model"):
        ColmapCamera(1, 7, 640, 480, (1.0, 2.0, 3.0, 4.0, 5.0)).bearings(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="needs 4 params"):
        _ = ColmapCamera(1, 1, 640, 480, (1.0, 2.0)).K
