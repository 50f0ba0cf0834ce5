"""relpose_batch end to end: both engines on a small COLMAP database and a small bag folder (same
rows up to order), bad pairs as status rows, kill -9 and resume, two_view_geometries read back by
pycolmap, CLI errors."""
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pycolmap
import pytest
import ray

from relpose_ros.batch import colmap_db as cdb
from relpose_ros.cli import batch as batch_cli
from relpose_ros.batch.camera_models import MODEL_IDS
from relpose_ros.batch.bag_source import BagSource
from relpose_ros.batch.config import load_params, params_from_dict
from relpose_ros.batch.engines import LocalEngine, RayEngine
from relpose_ros.batch.runner import run_batch
from relpose_ros.batch.sources import ColmapSource
from relpose_ros.batch.store import ResultStore, StoreError, read_results
from relpose_ros.batch.synthetic_db import instances, write_database
from relpose_ros.data.bags import write_matches_bag
from relpose_ros.data.trajectories import synth_frames

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "relpose_ros.cli.batch"]
NUM_GOOD = 16
PARAMS = load_params()  # the node's defaults: auto + ransac
COMPARED = ("pair_id", "id1", "id2", "name1", "name2", "chunk", "status", "certified", "method",
            "num_matches", "num_used", "num_inliers", "inliers", "error", "package_version", "params")


def _rot_deg(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


@pytest.fixture(scope="module")
def ray_cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def colmap_db(tmp_path_factory):
    """NUM_GOOD synthetic pairs (5 camera models, 20% outliers) + 4 bad pairs."""
    path = tmp_path_factory.mktemp("colmap") / "database.db"
    insts = instances(NUM_GOOD, num_points=40)
    write_database(path, insts)
    conn = sqlite3.connect(str(path))
    with conn:
        cam = cdb.write_camera(conn, MODEL_IDS["PINHOLE"], 640, 480, (800.0, 800.0, 320.0, 240.0))
        fov = cdb.write_camera(conn, 7, 640, 480, (800.0, 800.0, 320.0, 240.0, 0.5))  # FOV: unsupported
        ids = [cdb.write_image(conn, f"bad{k}.png", cam if k < 6 else fov) for k in range(8)]
        rng = np.random.default_rng(5)
        for i in ids:
            cdb.write_keypoints(conn, i, rng.uniform(0, 600, (30, 2)))
        cdb.write_matches(conn, ids[0], ids[1], [[0, 0], [1, 1], [2, 2]])  # too few
        nan_kp = rng.uniform(0, 600, (30, 2))
        nan_kp[4] = np.nan
        cdb.write_keypoints(conn, ids[2], nan_kp)
        cdb.write_matches(conn, ids[2], ids[3], np.tile(np.arange(30)[:, None], 2))  # NaN keypoint
        cdb.write_matches(conn, ids[4], ids[5], [[0, 0]] * 9 + [[40, 1]])  # index beyond the keypoints
        cdb.write_matches(conn, ids[6], ids[7], np.tile(np.arange(30)[:, None], 2))  # unsupported model
    conn.close()
    return path, insts


def _bag_folder(root: Path) -> Path:
    folder = root / "bags"
    folder.mkdir()
    for b in range(2):
        write_matches_bag(folder / f"run{b}", synth_frames(num_pairs=5, num_points=30, seed=b))
    fr = synth_frames(num_pairs=2, num_points=30, seed=9)
    nan_f1 = fr[0].f1.copy()
    nan_f1[3] = np.nan
    bad = [fr[0]._replace(f1=nan_f1), fr[1]._replace(f1=fr[1].f1[:4], f2=fr[1].f2[:4])]
    write_matches_bag(folder / "run2_bad", bad)
    (folder / "not_a_bag").mkdir()
    return folder


@pytest.fixture(scope="module")
def bag_folder(tmp_path_factory):
    return _bag_folder(tmp_path_factory.mktemp("bags"))


def _rows(out):
    return sorted(read_results(out).to_pylist(), key=lambda r: r["pair_id"])


def _assert_same_rows(a, b):
    assert len(a) == len(b) and [r["pair_id"] for r in a] == [r["pair_id"] for r in b]
    for x, y in zip(a, b):
        assert {k: x[k] for k in COMPARED} == {k: y[k] for k in COMPARED}
        for k in ("R", "t", "cost", "lower_bound", "gap"):
            if x[k] is None:
                assert y[k] is None
            else:
                np.testing.assert_allclose(x[k], y[k], rtol=1e-6, atol=1e-12)


@pytest.fixture(scope="module")
def colmap_local(colmap_db, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "local"
    summary = run_batch(ColmapSource(colmap_db[0]), out, LocalEngine(2), PARAMS, chunk_size=3, progress=False)
    return out, summary


def test_colmap_local_rows_correct_and_bad_pairs_reported(colmap_db, colmap_local):
    out, summary = colmap_local
    rows = _rows(out)
    assert summary["pairs"] == len(rows) == NUM_GOOD + 4
    good = [r for r in rows if r["name1"].startswith("pair")]
    assert len(good) == NUM_GOOD
    for r, inst in zip(good, colmap_db[1]):
        assert r["status"] == "certified" and r["certified"] and r["gap"] <= 1e-9 + 1e-6 * r["cost"]
        assert _rot_deg(np.reshape(r["R"], (3, 3)), inst.R) < 1.0
        assert np.degrees(np.arccos(np.clip(np.dot(r["t"], inst.t), -1, 1))) < 3.0
        assert r["focal_px"] > 790 and r["params"] == PARAMS.to_json()
        inl = np.unpackbits(np.frombuffer(r["inliers"], np.uint8), count=r["num_matches"]).astype(bool)
        assert inl.sum() == r["num_inliers"]
        assert np.mean(~inst.outliers[inl]) > 0.95  # the consensus is the true inliers
    bad = {r["name1"]: r for r in rows if r["name1"].startswith("bad")}
    assert bad["bad0.png"]["status"] == "insufficient_data"
    assert bad["bad2.png"]["status"] == "invalid_input" and "nan" in bad["bad2.png"]["error"].lower()
    assert bad["bad4.png"]["status"] == "invalid_input" and "beyond" in bad["bad4.png"]["error"]
    assert bad["bad6.png"]["status"] == "invalid_input" and "unsupported" in bad["bad6.png"]["error"]
    assert all(r["R"] is None and not r["certified"] for r in bad.values())
    assert summary["by_status"] == {"certified": NUM_GOOD, "insufficient_data": 1, "invalid_input": 3}


def test_colmap_ray_same_rows_as_local(colmap_db, colmap_local, ray_cluster, tmp_path):
    run_batch(ColmapSource(colmap_db[0]), tmp_path / "ray", RayEngine(), PARAMS, chunk_size=3, progress=False)
    assert ray.is_initialized()  # the engine leaves a cluster it did not start running
    _assert_same_rows(_rows(colmap_local[0]), _rows(tmp_path / "ray"))


def test_bags_both_engines_same_rows(bag_folder, ray_cluster, tmp_path):
    src = BagSource(bag_folder)
    assert [b.name for b in src.bags] == ["run0", "run1", "run2_bad"] and src.num_pairs == 12
    run_batch(src, tmp_path / "local", LocalEngine(2), PARAMS, chunk_size=4, progress=False)
    run_batch(BagSource(bag_folder), tmp_path / "ray", RayEngine(), PARAMS, chunk_size=4, progress=False)
    local = _rows(tmp_path / "local")
    _assert_same_rows(local, _rows(tmp_path / "ray"))
    by_status = [r["status"] for r in local]
    assert by_status[:10] == ["certified"] * 10
    assert by_status[10:] == ["invalid_input", "insufficient_data"]
    gt = [f for b in ("run0", "run1") for f in synth_frames(num_pairs=5, num_points=30, seed=int(b[-1]))]
    for r, f in zip(local[:10], gt):
        assert _rot_deg(np.reshape(r["R"], (3, 3)), f.R) < 0.5
        assert r["focal_px"] == f.focal_px  # the bag's stored focal length sets the pixel thresholds


def test_kill9_then_resume_loses_nothing_and_duplicates_nothing(colmap_db, colmap_local, tmp_path):
    db = tmp_path / "db.db"
    shutil.copy(colmap_db[0], db)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(CLI + ["colmap", str(db), "--out", str(out), "--workers", "1", "--chunk-size", "1",
                                   "--no-progress"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(out.glob("chunk-*.parquet"))) < 4 and proc.poll() is None:
        time.sleep(0.02)
    try:
        os.kill(proc.pid, signal.SIGKILL)  # the driver only: its workers must notice and exit
        proc.wait()
        assert _group_gone(proc.pid, timeout=10), "pool workers outlived the killed driver"
    finally:
        _kill_group(proc.pid)
    killed_at = ResultStore(out).finished()
    assert 4 <= len(killed_at) < NUM_GOOD + 4, "the run must be killed mid-way"
    partial = read_results(out)  # every chunk file left behind is complete and readable
    assert partial.num_rows == len(killed_at)
    summary = run_batch(ColmapSource(db), out, LocalEngine(2), PARAMS, chunk_size=1, progress=False)
    assert summary["resumed_chunks"] == len(killed_at)
    assert summary["this_run_pairs"] == NUM_GOOD + 4 - len(killed_at)
    rows = _rows(out)
    ids = [r["pair_id"] for r in rows]
    assert len(ids) == len(set(ids)) == NUM_GOOD + 4
    ref = _rows(colmap_local[0])
    for r in ref + rows:
        r["chunk"] = None  # chunk sizes differ between the two runs
    _assert_same_rows(ref, rows)


def _group_gone(pgid, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def _kill_group(pgid):
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def test_resume_refuses_other_parameters_and_force_restarts(colmap_db, tmp_path):
    src = ColmapSource(colmap_db[0])
    run_batch(src, tmp_path / "o", LocalEngine(1), PARAMS, chunk_size=50, progress=False)
    other = params_from_dict({"max_pairs": 30})
    with pytest.raises(StoreError, match="params"):
        run_batch(src, tmp_path / "o", LocalEngine(1), other, chunk_size=50, progress=False)
    again = run_batch(src, tmp_path / "o", LocalEngine(1), PARAMS, chunk_size=50, progress=False)
    assert again["this_run_pairs"] == 0 and again["pairs"] == NUM_GOOD + 4
    s = run_batch(src, tmp_path / "o", LocalEngine(1), other, chunk_size=50, force=True, progress=False)
    assert s["this_run_pairs"] == s["pairs"] == NUM_GOOD + 4 and s["resumed_chunks"] == 0
    assert {r["params"] for r in read_results(tmp_path / "o").to_pylist()} == {other.to_json()}


def test_cli_writes_two_view_geometries_read_back_by_pycolmap(colmap_db, tmp_path):
    db = tmp_path / "db.db"
    shutil.copy(colmap_db[0], db)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run(CLI + ["colmap", str(db), "--out", str(tmp_path / "o"), "--workers", "2",
                              "--write-two-view-geometries", "--no-progress"], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "certified: 80.0%" in r.stdout and "two_view_geometries: 20 rows" in r.stdout
    rows = {x["pair_id"]: x for x in read_results(tmp_path / "o").to_pylist()}
    pdb = pycolmap.Database.open(str(db))
    try:
        for pid, row in rows.items():
            i1, i2 = cdb.image_ids(pid)
            tvg = pdb.read_two_view_geometry(i1, i2)
            if row["status"] == "certified":
                assert tvg.config == pycolmap.TwoViewGeometryConfiguration.CALIBRATED
                assert len(tvg.inlier_matches) == row["num_inliers"]
                np.testing.assert_allclose(tvg.cam2_from_cam1.rotation.matrix(), np.reshape(row["R"], (3, 3)).T,
                                           atol=1e-9)
                K1, K2 = (pdb.read_camera(pdb.read_image(i).camera_id).calibration_matrix() for i in (i1, i2))
                k1, k2 = pdb.read_keypoints(i1)[:, :2], pdb.read_keypoints(i2)[:, :2]
                m = tvg.inlier_matches
                h1 = np.column_stack([k1[m[:, 0]], np.ones(len(m))])
                h2 = np.column_stack([k2[m[:, 1]], np.ones(len(m))])
                F = tvg.F
                d = np.abs(np.einsum("ij,jk,ik->i", h2, F, h1)) / np.linalg.norm((h1 @ F.T)[:, :2], axis=1)
                assert np.median(d) < 3.0  # pixels (cameras with distortion: F is approximate)
            else:
                assert tvg.config == pycolmap.TwoViewGeometryConfiguration.DEGENERATE
                assert len(tvg.inlier_matches) == 0
    finally:
        pdb.close()


@pytest.mark.parametrize("args, message", [
    (["colmap", "/nonexistent.db", "--out", "{tmp}/o"], "not found"),
    (["colmap", "{db}", "--out", "{tmp}/o", "--workers", "0"], "--workers"),
    (["colmap", "{db}", "--out", "{tmp}/o", "--chunk-size", "0"], "--chunk-size"),
    (["colmap", "{db}", "--out", "{tmp}/o", "--address", "auto"], "--address"),
    (["colmap", "{db}", "--out", "{tmp}/o", "--params-file", "{tmp}/bad.yaml"], "unknown parameter"),
    (["colmap", "{db}", "--out", "{tmp}/foreign"], "not empty"),
    (["bags", "{tmp}", "--out", "{tmp}/o"], "no rosbag2"),
    (["colmap", "{db}", "--out", "{tmp}/o", "--engine", "spark"], "invalid choice"),
])
def test_cli_bad_arguments_exit_nonzero_with_one_line(colmap_db, tmp_path, capsys, args, message):
    (tmp_path / "bad.yaml").write_text("/**:\n  ros__parameters:\n    metod: auto\n")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "keep.txt").write_text("x")
    argv = [a.format(tmp=tmp_path, db=colmap_db[0]) for a in args]
    try:
        code = batch_cli.main(argv)
    except SystemExit as exc:  # argparse: usage + error on stderr
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, (code, err)
    assert message in err and "Traceback" not in err
    assert (tmp_path / "foreign" / "keep.txt").exists()


def test_params_file_maps_node_parameters(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("relpose:\n  ros__parameters:\n    method: fast\n    robust: none\n    max_pairs: 50\n"
                 "    queue_size: 3\n    publish_uncertified: false\n")
    got = load_params(p)
    assert (got.method, got.robust, got.max_pairs, got.min_pairs) == ("fast", "none", 50, 8)
    assert got.solve_kwargs() == {"method": "fast", "robust": None, "abs_tol": 1e-9, "rel_tol": 1e-6,
                                  "min_pairs": 8, "refine": "sampson", "threshold_px": 1.0}
    with pytest.raises(ValueError, match="robust"):
        params_from_dict({"robust": "lmeds"})


def test_node_and_batch_map_parameters_alike():
    """The node's per-input keywords are SolveParams' mapping plus the input's weights and focal length."""
    from relpose_ros.batch.config import SOLVE_KEYS
    from relpose_ros.ros.params import CHOICES, PARAMETERS, choice_error, solve_config

    assert CHOICES["robust"] == ("none", "ransac", "gnc") and CHOICES["refine"] == ("sampson", "none")
    assert choice_error("refine", "none") is None and choice_error("robust", "lmeds")
    values = {**{k: v[0] for k, v in PARAMETERS.items()}, "method": "8pt", "robust": "none", "refine": "none"}
    kw = solve_config(values).solve_kwargs(None, 500.0)
    assert kw == {**params_from_dict({k: values[k] for k in SOLVE_KEYS}).solve_kwargs(),
                  "weights": None, "focal_px": 500.0}
    assert (kw["method"], kw["robust"], kw["refine"]) == ("8pt", None, None)
