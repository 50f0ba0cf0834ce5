"""Malformed numbers and files: a clear message and a non-zero exit (or ValueError), never silence."""
from __future__ import annotations

import numpy as np
import pytest

from relpose_ros.cli import record_tum, replay, synth_bag
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.bags import BagError, read_matches_bag, write_matches_bag
from relpose_ros.data.synthetic import make_instance
from relpose_ros.data.trajectories import synth_frames
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.problem import validate_bearings


@pytest.fixture(scope="module")
def inst():
    return make_instance(0, num_points=60, sigma_px=0.5)


# ------------------------------------------------------------------------------------ bearings
@pytest.mark.parametrize("scale", [1e154, 1e200, 1e300])
def test_huge_norm_bearings_normalize_instead_of_vanishing(inst, scale):
    p = validate_bearings(inst.f1 * scale, inst.f2 * scale)
    np.testing.assert_allclose(p.f1, inst.f1, atol=1e-15)
    np.testing.assert_allclose(p.f2, inst.f2, atol=1e-15)
    res = solve_relative_pose(inst.f1 * scale, inst.f2, method="auto", robust=None)
    assert res.certified and rotation_angle_deg(res.R, inst.R) < 0.5


def test_tiny_vectors_are_still_zero_vectors(inst):
    with pytest.raises(ValueError, match="zero vectors"):
        validate_bearings(inst.f1 * 1e-13, inst.f2)


@pytest.mark.parametrize("value", [None, 0, -3, 2.5, True])
def test_min_pairs_must_be_a_positive_integer(inst, value):
    with pytest.raises(ValueError, match="min_pairs must be a positive integer"):
        solve_relative_pose(inst.f1, inst.f2, min_pairs=value)


# ---------------------------------------------------------------------------------------- bags
def _corrupt_middle(path, n=2000):
    f = next(x for x in path.iterdir() if x.suffix in (".mcap", ".db3"))
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    data[mid:mid + n] = np.random.default_rng(0).bytes(n)
    f.write_bytes(bytes(data))


def test_corrupt_mcap_is_detected(tmp_path):
    bag = tmp_path / "bag"
    write_matches_bag(bag, synth_frames(20, 100))
    assert len(read_matches_bag(bag)) == 20
    _corrupt_middle(bag)
    with pytest.raises(BagError, match="corrupt MCAP file"):
        read_matches_bag(bag)


def test_structurally_corrupt_sqlite3_is_detected(tmp_path):
    """sqlite3 has no checksums on message blobs (MCAP is the storage with CRCs); its own
    integrity check still catches damaged b-tree pages."""
    bag = tmp_path / "bag"
    write_matches_bag(bag, synth_frames(20, 100), "sqlite3")
    db = next(bag.glob("*.db3"))
    data = bytearray(db.read_bytes())
    page = int.from_bytes(data[16:18], "big")
    data[page:page + 64] = np.random.default_rng(1).bytes(64)  # the header of page 2
    db.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt sqlite3 file"):
        read_matches_bag(bag)


def test_replay_of_a_corrupt_mcap_exits_2(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_matches_bag(bag, synth_frames(20, 100))
    _corrupt_middle(bag)
    assert replay.main([str(bag), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "corrupt MCAP file" in err and "CRC mismatch" in err


def _bag_without_data_crc(bag, flip: bool = False):
    """A 5-frame MCAP bag with its data-section CRC zeroed (and one byte flipped if flip)."""
    from relpose_ros.data.mcap_crc import OP_DATA_END, _records

    write_matches_bag(bag, synth_frames(5, 100))
    f = next(bag.glob("*.mcap"))
    data = bytearray(f.read_bytes())
    with open(f, "rb") as fh:
        end = [pos for op, pos, _, _ in _records(fh, len(data)) if op == OP_DATA_END][0]
    data[end + 9:end + 13] = b"\0\0\0\0"
    if flip:
        data[len(data) // 3] ^= 0xFF
    f.write_bytes(bytes(data))
    return bag


def test_mcap_chunk_crc_is_checked_by_the_reader(tmp_path):
    """The data-section CRC zeroed: the chunk CRC alone still catches a flipped message byte."""
    bag = _bag_without_data_crc(tmp_path / "bag", flip=True)
    with pytest.raises(BagError, match="[Cc]hecksum|CRC|corrupt"):
        read_matches_bag(bag)


def test_replay_checks_and_reads_the_bag_once(tmp_path, capsys, monkeypatch):
    """One CRC pass and one read per replay; the storage warnings still reach stderr."""
    from relpose_ros.cli.common import CliError
    from relpose_ros.data import bags

    bag = _bag_without_data_crc(tmp_path / "bag")  # no data-section CRC: a warning, not an error
    calls = {"crc": 0, "read": 0}

    def counted(name, fn):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return fn(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(bags, "verify_crcs", counted("crc", bags.verify_crcs))
    monkeypatch.setattr(bags, "Reader", counted("read", bags.Reader))
    seen = []

    def stop(a, msgs):
        seen.append(msgs)
        raise CliError("stopped before the node")

    monkeypatch.setattr(replay, "_replay", stop)
    assert replay.main([str(bag), "--quiet"]) == 2
    assert calls == {"crc": 1, "read": 1}
    assert len(seen[0]) == 5 and all(isinstance(raw, bytes) for _, raw in seen[0])
    assert "no data-section CRC" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ CLI
@pytest.mark.parametrize("args,text", [(["--rate", "nan"], "--rate"), (["--rate", "-1"], "--rate"),
                                       (["--timeout", "-1"], "--timeout"), (["--timeout", "inf"], "--timeout"),
                                       (["--queue-size", "0"], "--queue-size")])
def test_replay_refuses_bad_numbers(tmp_path, capsys, args, text):
    with pytest.raises(SystemExit) as exc:
        replay.main([str(tmp_path), *args])
    assert exc.value.code == 2 and text in capsys.readouterr().err


@pytest.mark.parametrize("args,text", [(["--sigma", "nan"], "--sigma"), (["--sigma", "-0.5"], "--sigma"),
                                       (["--points", "0"], "--points"), (["--pairs", "0"], "--pairs"),
                                       (["--rate-hz", "0"], "--rate-hz")])
def test_synth_bag_refuses_bad_numbers(tmp_path, capsys, args, text):
    with pytest.raises(SystemExit) as exc:
        synth_bag.main([str(tmp_path / "out"), *args])
    assert exc.value.code == 2 and text in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_synth_bag_refuses_an_existing_output_unless_forced(tmp_path, capsys):
    out = tmp_path / "out"
    assert synth_bag.main([str(out), "--pairs", "2", "--points", "10"]) == 0
    assert synth_bag.main([str(out), "--pairs", "3", "--points", "10"]) == 2
    assert "use --force" in capsys.readouterr().err and len(read_matches_bag(out)) == 2
    assert synth_bag.main([str(out), "--pairs", "3", "--points", "10", "--force"]) == 0
    assert len(read_matches_bag(out)) == 3


def test_force_never_removes_something_that_is_not_a_bag(tmp_path, capsys):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "thesis.tex").write_text("precious")
    assert synth_bag.main([str(tmp_path / "notes"), "--force"]) == 2
    assert (tmp_path / "notes" / "thesis.tex").read_text() == "precious"


def test_replay_refuses_to_overwrite_a_report_before_replaying(tmp_path, capsys):
    report = tmp_path / "r.json"
    report.write_text("keep me")
    code = replay.main([str(tmp_path / "no_such_bag"), "--report", str(report), "--quiet"])
    assert code == 2 and "use --force" in capsys.readouterr().err  # refused before the bag is read
    assert report.read_text() == "keep me"
    plot = tmp_path / "p.png"
    plot.write_bytes(b"png")
    assert replay.main([str(tmp_path / "no_such_bag"), "--plot", str(plot)]) == 2
    assert plot.read_bytes() == b"png"


def test_record_tum_refuses_an_existing_output_before_matching(tmp_path, capsys):
    out = tmp_path / "bag"
    write_matches_bag(out, synth_frames(1, 10))
    # the sequence folder does not even exist: the output check comes first
    assert record_tum.main([str(tmp_path / "no_such_sequence"), str(out)]) == 2
    assert "use --force" in capsys.readouterr().err
