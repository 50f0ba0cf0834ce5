"""bench/thresholds.py: variant labels and the per-grid best-threshold choice."""
from __future__ import annotations

import math

import pytest

from relpose_ros.bench import report, thresholds as TH


def _rows():
    """Method a is best at 2 px (median 1.0 vs 3.0 / 2.0), b at 1 px; one failure (inf) counts."""
    errs = {("a", 1.0): [3.0, 3.0, 3.0], ("a", 2.0): [1.0, 1.0, 9.0], ("a", 3.0): [2.0, 2.0, math.inf],
            ("b", 1.0): [0.5, 0.5, 0.5], ("b", 2.0): [0.5, 0.6, 0.6], ("b", 3.0): [math.inf, math.inf, 0.1]}
    rows = []
    for (m, th), es in errs.items():
        for k, e in enumerate(es):
            rows.append({"method": m, "threshold_px": th, "pose_err_deg": e, "grid": "g", "instance": k,
                         "cell": "c0" if k < 2 else "c1", "rot_err_gt_deg": e / 2, "trans_err_gt_deg": e,
                         "status": "uncertified", "certified": False, "time_ms": 1.0})
    return rows


def test_best_threshold_is_the_lowest_pooled_median():
    rows = _rows()
    assert TH.threshold_scores(rows, "a") == {1.0: 3.0, 2.0: 1.0, 3.0: 2.0}
    assert TH.best_threshold(rows, "a") == 2.0
    assert TH.best_threshold(rows, "b") == 1.0  # 0.5 ties nothing; 3 px has two failures (median inf)
    best = TH.best_rows(rows, ["a", "b"])
    assert {r["method"] for r in best} == {"a @ 2 px", "b @ 1 px"}
    assert len(best) == 6 and all(float(r["threshold_px"]) in (1.0, 2.0) for r in best)


def test_ties_go_to_the_smaller_threshold_and_nan_rows_are_ignored():
    rows = [{"method": "a", "threshold_px": th, "pose_err_deg": e}
            for th, e in ((1.0, 2.0), (2.0, 2.0), (3.0, math.nan))]
    assert TH.best_threshold(rows, "a") == 1.0
    with pytest.raises(ValueError):
        TH.best_threshold([{"method": "a", "threshold_px": 1.0, "pose_err_deg": math.nan}], "a")


def test_labels_only_for_a_sweep():
    rows = _rows()
    one = [r for r in rows if r["threshold_px"] == 1.0]
    assert not TH.is_sweep(one) and TH.labelled(one)[0]["method"] == "a"
    assert TH.variant_names(["a", "b"], one) == ["a", "b"]
    assert TH.variant_names(["b", "a"], rows)[:3] == ["b @ 1 px", "b @ 2 px", "b @ 3 px"]
    assert {r["method"] for r in TH.labelled(rows)} == {TH.variant_label(m, t) for m in "ab" for t in (1, 2, 3)}
    assert rows[0]["method"] == "a"  # copies: the input rows are untouched


def test_choice_table_marks_the_best():
    lines = TH.choice_table(_rows(), ["a", "b"])
    assert lines[0] == "| method | 1 px | 2 px | 3 px | best |"
    assert lines[2] == "| a | 3 | **1** | 2 | 2 px |"
    assert lines[3].startswith("| b | **0.5** | 0.6 | inf |")


def test_accuracy_table_on_best_rows():
    best = TH.best_rows(_rows(), ["a", "b"])
    lines = report.accuracy_table(best, ["a @ 2 px", "b @ 1 px"], lambda r: r["cell"], "cell", ["c0", "c1"])
    assert lines[2].startswith("| c0 | a @ 2 px | 2 | 0.5 | 1 |")
    assert lines[5].startswith("| c1 | b @ 1 px | 1 |")


def test_paired_table_counts_instances():
    best = TH.best_rows(_rows(), ["a", "b"])
    lines = TH.paired_table(best, "a @ 2 px", "b @ 1 px", lambda r: "all", ["all"])
    # pose errors a: 1, 1, 9 vs b: 0.5, 0.5, 0.5 -> a lower in 0 of 3
    assert lines[2] == "| all | 0/3 | 0/3 |"
    lines = TH.paired_table(best, "b @ 1 px", "a @ 2 px", lambda r: "all", ["all"])
    assert lines[2] == "| all | 3/3 | 3/3 |"
