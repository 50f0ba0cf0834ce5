"""Matches bags: synthetic round trip (MCAP, sqlite3), replay through the real node, bad input."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from relpose_ros.evaluation import replay_scoring as ev
from relpose_ros.data.bags import BagError, read_matches_bag, write_matches_bag
from relpose_ros.data.frames import MatchFrame
from relpose_ros.data.synthetic import FOCAL_PX
from relpose_ros.ros.replay import parse_stamp
from relpose_ros.data.trajectories import synth_frames
from relpose_ros.cli import replay, synth_bag


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_synth_bag_round_trip(tmp_path, storage):
    bag = tmp_path / "synth"
    assert synth_bag.main([str(bag), "--pairs", "3", "--points", "40", "--storage", storage]) == 0
    expected = synth_frames(3, 40, 0.5)
    back = read_matches_bag(bag)
    assert len(back) == 3
    for e, b in zip(expected, back):
        assert b.stamp_ns == e.stamp_ns and b.frame_id == "camera_optical" and b.weights is None
        assert np.array_equal(b.f1, e.f1) and np.array_equal(b.f2, e.f2)
        assert np.allclose(b.R, e.R, atol=1e-12) and np.allclose(b.t, e.t, atol=1e-12)
        assert b.focal_px == e.focal_px == FOCAL_PX  # stored with the matches for the pixel thresholds
    assert 0.05 < np.linalg.norm(back[0].t) < 1.0  # a handheld step, metric


def test_weights_and_missing_ground_truth(tmp_path):
    f = synth_frames(1, 12)[0]
    frames = [f._replace(weights=np.linspace(0.5, 1, 12)), f._replace(stamp_ns=f.stamp_ns + 1, R=None, t=None)]
    write_matches_bag(tmp_path / "b", frames)
    back = read_matches_bag(tmp_path / "b")
    assert np.allclose(back[0].weights, frames[0].weights) and back[1].R is None
    frames = [f._replace(focal_px=None)]  # a recorder that does not know its camera: no field
    write_matches_bag(tmp_path / "c", frames)
    assert read_matches_bag(tmp_path / "c")[0].focal_px is None
    with pytest.raises(BagError):
        write_matches_bag(tmp_path / "b", frames)  # never overwrites


def test_evaluate_accounting():
    f = synth_frames(3, 10)
    poses = {f[0].stamp_ns: (f[0].R, f[0].t)}
    diags = {f[0].stamp_ns: (0, {"certified": "true", "gap": "1e-12", "status": "certified"}),
             f[1].stamp_ns: (2, {"certified": "false", "status": "invalid_input"})}
    rows = ev.evaluate(f, poses, diags, dropped=0)
    assert [r.outcome for r in rows] == ["pose", "diagnostic", "missing"]
    assert rows[0].rot_err_deg < 1e-6 and rows[1].level == "ERROR"
    s = ev.summarize(ev.evaluate(f, poses, diags, dropped=1), 1)
    assert s["missing"] == 0 and s["certified_fraction"] == 0.5
    assert parse_stamp("12.000000042") == 12 * 10**9 + 42


def test_replay_through_real_node(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", "43")
    good = synth_frames(2, 40, 0.5, seed=3)
    tiny = MatchFrame(good[-1].stamp_ns + 10**8, "camera_optical", good[0].f1[:5], good[0].f2[:5],
                      None, good[0].R, good[0].t)  # below min_pairs: an ERROR diagnostic, no pose
    write_matches_bag(tmp_path / "bag", good + [tiny])
    report, plot = tmp_path / "r.json", tmp_path / "r.png"
    code = replay.main([str(tmp_path / "bag"), "--fast", "--method", "sdp", "--report", str(report),
                        "--plot", str(plot), "--quiet", "--timeout", "60"])
    out = capsys.readouterr().out
    assert code == 0, out
    doc = json.loads(report.read_text())
    assert [p["outcome"] for p in doc["pairs"]] == ["pose", "pose", "diagnostic"]
    assert doc["pairs"][2]["level"] == "ERROR" and "min_pairs" in doc["pairs"][2]["message"]
    s = doc["summary"]
    assert s["poses"] == 2 and s["missing"] == 0 and s["dropped"] == 0 and s["certified"] == 2
    assert s["rot_err_deg_max"] < 0.5 and s["trans_err_deg_max"] < 10
    assert plot.stat().st_size > 1000 and "certified 2/3" in out


def _bag_without_topics(path):
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))


def _corrupt_bag(path):
    path.mkdir()
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9, storage_identifier: mcap")
    (path / "corrupt.mcap").write_bytes(b"\x00garbage")


def _truncated_bag(path):
    write_matches_bag(path, synth_frames(2, 20))
    mcap = next(path.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:200])


@pytest.mark.parametrize("make", [None, _bag_without_topics, _corrupt_bag, _truncated_bag])
def test_replay_bad_bag_one_line(tmp_path, capsys, make):
    bag = tmp_path / "bag"
    if make is not None:
        make(bag)
    code = replay.main([str(bag), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("relpose_replay: error:"), err


def test_replay_bad_bag_subprocess_no_traceback(tmp_path):
    _corrupt_bag(tmp_path / "bag")
    p = subprocess.run([sys.executable, "-m", "relpose_ros.cli.replay", str(tmp_path / "bag")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr and p.stderr.count("\n") == 1


def test_replay_invalid_method_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", "44")
    write_matches_bag(tmp_path / "bag", synth_frames(1, 20))
    code = replay.main([str(tmp_path / "bag"), "--method", "bogus", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("relpose_replay: error: node refused its parameters")
