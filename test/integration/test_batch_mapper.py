"""COLMAP's incremental mapper (pycolmap.incremental_mapping) reads the two_view_geometries that
relpose_batch --write-two-view-geometries writes: on a tiny synthetic database (6 views of one scene,
20% outlier matches) it registers every image from our rows alone, with the true relative rotations,
and the same database without two-view rows gives it nothing to map."""
import shutil
import sqlite3

import numpy as np
import pycolmap
import pytest

from relpose_ros.batch import colmap_db as cdb
from relpose_ros.batch.camera_models import MODEL_IDS
from relpose_ros.batch.config import load_params
from relpose_ros.batch.engines import LocalEngine
from relpose_ros.batch.runner import run_batch
from relpose_ros.batch.sources import ColmapSource
from relpose_ros.batch.store import read_results
from relpose_ros.batch.tasks import inlier_mask
from relpose_ros.geometry.so3 import exp_so3

NUM_VIEWS, NUM_POINTS, OUTLIERS = 6, 300, 0.2
W, H, F = 640, 480, 500.0
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])


def _scene(rng):
    """Points in a box at 4-7 m; cameras on a 3 m arc around it, looking at its centre (world
    frame = camera 1). Returns points (P, 3) and cam_from_world (R, t) per view."""
    X = rng.uniform([-2, -1.5, 4], [2, 1.5, 7], (NUM_POINTS, 3))
    centre = np.array([0, 0, 5.5])
    poses = []
    for k in range(NUM_VIEWS):
        a = np.radians(-15 + 6 * k)
        c = centre + 5.5 * np.array([np.sin(a), 0.1 * np.cos(3 * a), -np.cos(a)])
        z = (centre - c) / np.linalg.norm(centre - c)
        x = np.cross([0, 1.0, 0], z)
        x /= np.linalg.norm(x)
        R_wc = np.column_stack([x, np.cross(z, x), z]) @ exp_so3(rng.normal(0, 0.01, 3))
        poses.append((R_wc.T, -R_wc.T @ c))
    return X, poses


def _write_scene_database(path, rng):
    X, poses = _scene(rng)
    conn = sqlite3.connect(str(path))
    with conn:
        cdb.create_tables(conn)
        cam = cdb.write_camera(conn, MODEL_IDS["PINHOLE"], W, H, (F, F, W / 2, H / 2))
        ids, index = [], []
        for k, (R, t) in enumerate(poses):
            x = (K @ (X @ R.T + t).T).T
            uv = x[:, :2] / x[:, 2:] + rng.normal(0, 0.5, (NUM_POINTS, 2))
            order = rng.permutation(NUM_POINTS)  # keypoint k of the image is point order[k]
            ids.append(cdb.write_image(conn, f"view{k}.png", cam))
            cdb.write_keypoints(conn, ids[-1], uv[order])
            index.append(np.argsort(order))  # point -> keypoint
        for a in range(NUM_VIEWS):
            for b in range(a + 1, NUM_VIEWS):
                m = np.column_stack([index[a], index[b]])
                bad = rng.random(NUM_POINTS) < OUTLIERS
                m[bad, 1] = rng.integers(0, NUM_POINTS, bad.sum())
                cdb.write_matches(conn, ids[a], ids[b], m)
    conn.close()
    return ids, poses


@pytest.fixture(scope="module")
def scene_db(tmp_path_factory):
    root = tmp_path_factory.mktemp("mapper")
    db = root / "database.db"
    ids, poses = _write_scene_database(db, np.random.default_rng(3))
    run_batch(ColmapSource(db), root / "out", LocalEngine(1), load_params(), progress=False)
    rows = read_results(root / "out").select(["pair_id", "status", "R", "t", "inliers", "num_matches"]).to_pylist()
    bare = root / "bare.db"
    shutil.copy(db, bare)  # no two_view_geometries
    cdb.write_results(db, rows, [inlier_mask(r) for r in rows])
    return root, db, bare, ids, poses


def _options():
    opts = pycolmap.IncrementalPipelineOptions()
    opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    opts.random_seed, opts.num_threads, opts.extract_colors = 0, 1, False
    return opts


def _rot_deg(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


def test_rows_are_well_formed_for_colmap(scene_db):
    _, db, _, ids, _ = scene_db
    pdb = pycolmap.Database.open(str(db))
    try:
        for a in range(NUM_VIEWS):
            for b in range(a + 1, NUM_VIEWS):
                tvg = pdb.read_two_view_geometry(ids[a], ids[b])
                matches = pdb.read_matches(ids[a], ids[b])
                assert tvg.config == pycolmap.TwoViewGeometryConfiguration.CALIBRATED
                inl = {tuple(r) for r in tvg.inlier_matches}
                assert inl <= {tuple(r) for r in matches}  # (idx in image 1, idx in image 2), pair order
                assert 0.7 * len(matches) < len(inl) < len(matches)  # 20% outliers rejected
                R, t = tvg.cam2_from_cam1.rotation.matrix(), tvg.cam2_from_cam1.translation
                x = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
                E = tvg.E / np.linalg.norm(tvg.E)
                assert min(np.linalg.norm(E - s * x @ R / np.linalg.norm(x @ R)) for s in (1, -1)) < 1e-9
                Fm = np.linalg.inv(K).T @ tvg.E @ np.linalg.inv(K)
                assert np.allclose(tvg.F / np.linalg.norm(tvg.F), Fm / np.linalg.norm(Fm) * np.sign(
                    np.sum(tvg.F * Fm)), atol=1e-9)
    finally:
        pdb.close()


def test_mapper_registers_every_image_from_our_rows(scene_db):
    root, db, _, ids, poses = scene_db
    recs = pycolmap.incremental_mapping(str(db), str(root), str(root / "sparse"), options=_options())
    assert recs, "the mapper built no model from our two_view_geometries"
    rec = max(recs.values(), key=lambda r: r.num_reg_images())
    assert rec.num_reg_images() == NUM_VIEWS and rec.compute_mean_reprojection_error() < 1.0
    est = {im.image_id: im.cam_from_world().rotation.matrix() for im in rec.images.values() if im.has_pose}
    for a in range(NUM_VIEWS):
        for b in range(a + 1, NUM_VIEWS):
            R_true = poses[b][0] @ poses[a][0].T  # cam b from cam a
            assert _rot_deg(est[ids[b]] @ est[ids[a]].T, R_true) < 0.2


def test_mapper_has_nothing_without_two_view_rows(scene_db):
    root, _, bare, _, _ = scene_db
    recs = pycolmap.incremental_mapping(str(bare), str(root), str(root / "sparse_bare"), options=_options())
    assert sum(r.num_reg_images() for r in recs.values()) == 0


def test_config_codes_are_colmaps():
    enum = pycolmap.TwoViewGeometryConfiguration
    assert {name: int(getattr(enum, name)) for name in cdb.CONFIGS} == cdb.CONFIGS
    assert {cdb.config_for_status(s) for s in ("certified", "uncertified")} == {int(enum.CALIBRATED)}
    assert cdb.config_for_status("ambiguous") == int(enum.PLANAR_OR_PANORAMIC)
    assert cdb.config_for_status("no_consensus") == int(enum.DEGENERATE)
