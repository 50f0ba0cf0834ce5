"""relpose_batch against COLMAP's own geometric verification on TUM freiburg1_xyz, vs ground truth.

    .venv/bin/python experiments/colmap_fr1_xyz.py SEQ_DIR --images 16 --out /tmp/fr1_colmap \
        --md docs/batch_fr1_xyz.md --plot docs/batch_fr1_xyz.png

1. a COLMAP database from --images frames spread over the sequence: pycolmap CPU SIFT
   extraction (one FULL_OPENCV camera with the freiburg1 intrinsics and distortion of
   relpose_ros.data.tum, principal point shifted by +0.5 px to COLMAP's pixel convention), then
   exhaustive matching, which runs COLMAP's geometric verification (two_view_geometries);
2. COLMAP's verification alone timed again on a copy (pycolmap.verify_matches);
3. relpose_batch on the same raw matches (node defaults), with --write-two-view-geometries into a
   copy of the database;
4. both against the TUM ground truth: rotation and translation-direction errors, AUC, certified
   fraction, our labels vs COLMAP's configurations, time per pair;
5. COLMAP's incremental mapper on each database with the same options, as is and seeded by the
   stored initial-pair pose (experiments/colmap_mapping.py), scored against the ground truth.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
from colmap_mapping import map_both
from colmap_mapping import markdown as mapping_markdown
from colmap_mapping import plot_axes as mapping_plot

import relpose_ros  # noqa: F401 - one BLAS thread before numpy work
from relpose_ros.batch import colmap_db as cdb
from relpose_ros.batch.store import read_results
from relpose_ros.data.tum import CAMERAS, load_sequence

MIN_BASELINE_M = 0.02  # translation-direction errors only where the baseline is at least this


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    if a.from_report:
        return _render(json.loads(Path(a.from_report).read_text()), a)
    import pycolmap

    load0 = os.getloadavg()[0]
    out = Path(a.out)
    if out.exists():
        shutil.rmtree(out)
    (out / "images").mkdir(parents=True)
    seq = load_sequence(a.seq)
    pick = np.unique(np.round(np.linspace(0, len(seq.images) - 1, a.images)).astype(int))
    names = {}
    for k in pick:
        shutil.copy(seq.images[k], out / "images" / seq.images[k].name)
        names[seq.images[k].name] = int(k)
    db = out / "colmap.db"
    timings = {"extract_s": _extract(pycolmap, db, out / "images", a), "match_and_verify_s": _match(pycolmap, db, a)}
    timings["colmap_verify_s"], n_pairs = _verify_again(pycolmap, db, out)
    ours_db = out / "relpose.db"
    shutil.copy(db, ours_db)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "relpose_ros.cli.batch", "colmap", str(ours_db), "--out", str(out / "batch"),
           "--write-two-view-geometries", "--no-progress", "--json"]
    cmd += ["--workers", str(a.workers)] if a.workers else []
    run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    timings["relpose_batch_wall_s"] = time.perf_counter() - t0
    summary = json.loads(run.stdout)
    rows = read_results(out / "batch").to_pylist()
    colmap = cdb.read_two_view_geometries(db)
    cmp = compare(rows, colmap, seq, names, ours_db)
    with cdb.ColmapDatabase(db) as d:
        cam_params = next(iter(d.cameras.values())).params
    mapping = map_both(pycolmap, out, seq, names, cam_params)
    report = {"images": len(pick), "pairs": len(rows), "verified_pairs_timed": n_pairs, "timings": timings,
              "summary": summary, "comparison": cmp, "mapping": mapping, "command": _command(a), "plot": a.plot,
              "load_average": [load0, os.getloadavg()[0]]}
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float))
    return _render(report, a)


def _render(report: dict, a) -> int:
    md = markdown(report)
    print(md)
    if a.md:
        Path(a.md).write_text(md + "\n")
    if a.plot:
        plot(report["comparison"], a.plot, report["mapping"])
    return 0


def _command(a) -> str:
    """The command line, with the sequence folder as SEQ."""
    args = [f"--images {a.images}", f"--out {a.out}"] + [f"--{k} {v}" for k, v in (("md", a.md), ("plot", a.plot)) if v]
    args += [f"--max-features {a.max_features}"] if a.max_features != 2048 else []
    args += [f"--workers {a.workers}"] if a.workers else []
    return ".venv/bin/python experiments/colmap_fr1_xyz.py SEQ " + " ".join(args)


def _parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("seq", help="TUM sequence folder (rgb.txt, groundtruth.txt, rgb/)")
    p.add_argument("--images", type=int, default=16, help="frames spread over the sequence (default 16)")
    p.add_argument("--max-features", type=int, default=2048, help="SIFT features per image")
    p.add_argument("--workers", type=int, default=None, help="relpose_batch --workers")
    p.add_argument("--out", default="/tmp/fr1_colmap", help="work folder (replaced)")
    p.add_argument("--md", default=None, help="write the markdown report here")
    p.add_argument("--plot", default=None, help="write the PNG here")
    p.add_argument("--from-report", default=None, metavar="REPORT_JSON",
                   help="only re-render --md / --plot from an earlier run's OUT/report.json")
    return p


# ----------------------------------------------------------------------------------- COLMAP steps
def _extract(pycolmap, db, images, a) -> float:
    cam = CAMERAS["freiburg1"]
    k1, k2, p1, p2, k3 = cam.dist
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "FULL_OPENCV"
    reader.camera_params = ",".join(map(str, (cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5, k1, k2, p1, p2, k3, 0, 0, 0)))
    ext = pycolmap.FeatureExtractionOptions()
    ext.sift.max_num_features = a.max_features
    ext.num_threads = 2
    t0 = time.perf_counter()
    pycolmap.extract_features(db, images, camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader,
                              extraction_options=ext, device=pycolmap.Device.cpu)
    return time.perf_counter() - t0


def _verification_options(pycolmap):
    """COLMAP's defaults, plus its relative pose (off by default) and a fixed RANSAC seed."""
    opts = pycolmap.TwoViewGeometryOptions()
    opts.compute_relative_pose = True
    opts.ransac.random_seed = 0
    return opts


def _match(pycolmap, db, a) -> float:
    opts = pycolmap.FeatureMatchingOptions()
    opts.num_threads = 2
    t0 = time.perf_counter()
    pycolmap.match_exhaustive(db, matching_options=opts, verification_options=_verification_options(pycolmap),
                              device=pycolmap.Device.cpu)
    return time.perf_counter() - t0


def _verify_again(pycolmap, db, out: Path):
    """COLMAP's geometric verification alone, on a copy without two_view_geometries."""
    import sqlite3

    copy = out / "verify_timing.db"
    shutil.copy(db, copy)
    conn = sqlite3.connect(str(copy))
    with conn:
        conn.execute("DELETE FROM two_view_geometries")
        names = dict(conn.execute("SELECT image_id, name FROM images"))
        pairs = [cdb.image_ids(r[0]) for r in conn.execute("SELECT pair_id FROM matches WHERE rows > 0")]
    conn.close()
    (out / "pairs.txt").write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pairs))
    t0 = time.perf_counter()
    pycolmap.verify_matches(copy, out / "pairs.txt", options=_verification_options(pycolmap))
    return time.perf_counter() - t0, len(pairs)


# ------------------------------------------------------------------------------------- comparison
def _rot_err(A, B) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1))))


def _dir_err(t, g) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(t, g) / np.linalg.norm(t) / np.linalg.norm(g), -1, 1))))


def _colmap_pose(d):
    """COLMAP's cam2_from_cam1 -> ours (camera 2 in camera 1), or None."""
    from scipy.spatial.transform import Rotation

    if d is None or d["qvec"] is None or d["tvec"] is None or not np.any(d["tvec"]):
        return None
    w, x, y, z = d["qvec"]
    Rc = Rotation.from_quat([x, y, z, w]).as_matrix()
    t = -Rc.T @ d["tvec"]
    return Rc.T, t / np.linalg.norm(t)


def compare(rows, colmap, seq, names, ours_db) -> dict:
    with cdb.ColmapDatabase(ours_db) as db:
        frame = {i: names[db.name_of(i)] for i in db.images}
    per_pair = []
    for r in rows:
        i, j = frame[r["id1"]], frame[r["id2"]]
        T = seq.relative_pose(i, j)
        Rg, tg = T[:3, :3], T[:3, 3]
        c = colmap.get(r["pair_id"])
        cp = _colmap_pose(c)
        base = float(np.linalg.norm(tg))
        e = {"pair_id": r["pair_id"], "frames": (i, j), "baseline_m": base, "status": r["status"],
             "certified": r["certified"], "num_matches": r["num_matches"], "num_inliers": r["num_inliers"],
             "colmap_config": cdb.CONFIG_NAMES.get(c["config"], "none") if c else "none",
             "colmap_inliers": 0 if c is None else len(c["inliers"]), "task_time_s": r["task_time_s"]}
        if r["R"] is not None:
            R = np.reshape(r["R"], (3, 3))
            e["ours_rot"] = _rot_err(R, Rg)
            e["ours_dir"] = _dir_err(np.asarray(r["t"]), tg) if base >= MIN_BASELINE_M else None
        if cp is not None:
            e["colmap_rot"] = _rot_err(cp[0], Rg)
            e["colmap_dir"] = _dir_err(cp[1], tg) if base >= MIN_BASELINE_M else None
        per_pair.append(e)
    both = [e for e in per_pair if "ours_rot" in e and "colmap_rot" in e]
    return {"per_pair": per_pair, "both_posed": len(both),
            "ours": _stats(both, "ours"), "colmap": _stats(both, "colmap"),
            "ours_all": _stats([e for e in per_pair if "ours_rot" in e], "ours"),
            "colmap_all": _stats([e for e in per_pair if "colmap_rot" in e], "colmap"),
            "labels": Counter(f"{e['status']} / {e['colmap_config']}" for e in per_pair),
            "certified": sum(e["certified"] for e in per_pair)}


def _stats(pairs, who) -> dict:
    if not pairs:
        return {"n": 0}
    rot = np.array([e[f"{who}_rot"] for e in pairs])
    dirs = np.array([e[f"{who}_dir"] for e in pairs if e[f"{who}_dir"] is not None])
    pose = np.array([max(e[f"{who}_rot"], e[f"{who}_dir"]) for e in pairs if e[f"{who}_dir"] is not None])
    return {"n": len(pairs), "rot_median": float(np.median(rot)), "rot_p90": float(np.percentile(rot, 90)),
            "dir_n": len(dirs), "dir_median": float(np.median(dirs)) if len(dirs) else None,
            "auc5": _auc(pose, 5), "auc10": _auc(pose, 10), "auc20": _auc(pose, 20)}


def _auc(err, limit) -> float | None:
    """Area under the recall curve of the pose error up to limit degrees, normalized (SuperGlue)."""
    if len(err) == 0:
        return None
    e = np.sort(err)
    rec = np.arange(1, len(e) + 1) / len(e)
    e, rec = np.r_[0.0, e], np.r_[0.0, rec]
    k = np.searchsorted(e, limit)
    x = np.r_[e[:k], limit]
    y = np.r_[rec[:k], rec[k - 1]]
    return float(np.trapezoid(y, x) / limit)


# ----------------------------------------------------------------------------------------- report
def markdown(rep: dict) -> str:
    c, t, s = rep["comparison"], rep["timings"], rep["summary"]
    n = rep["pairs"]

    def row(name, st, extra):
        if not st.get("n"):
            return f"| {name} | 0 | | | | | | {extra} |"
        d = "n/a" if st["dir_median"] is None else f"{st['dir_median']:.2f}"
        return (f"| {name} | {st['n']} | {st['rot_median']:.3f} | {st['rot_p90']:.3f} | {d} (n {st['dir_n']}) | "
                f"{100 * st['auc5']:.1f} | {100 * st['auc10']:.1f} | {extra} |")

    ours_pp = np.median([e["task_time_s"] for e in c["per_pair"]])
    colmap_pp = t["colmap_verify_s"] / max(1, rep["verified_pairs_timed"])
    lines = ["# relpose_batch and COLMAP on TUM freiburg1_xyz (written by experiments/colmap_fr1_xyz.py)", "",
             f"`{rep['command']}` (SEQ: the TUM `rgbd_dataset_freiburg1_xyz` folder; discussion in "
             "[batch.md](batch.md))", ""]
    if rep.get("plot"):
        lines += [f"![fr1_xyz]({Path(rep['plot']).name})", ""]
    lines += [f"{rep['images']} images, {n} matched pairs; ground truth: TUM (translation direction only where "
             f"the baseline is >= {100 * MIN_BASELINE_M:.0f} cm).", "",
             "| on the pairs both posed | pairs | rot. err. median (deg) | p90 | t-dir. err. median (deg) | "
             "AUC@5 (%) | AUC@10 (%) | time per pair |", "|---|---|---|---|---|---|---|---|",
             row("relpose_batch (node defaults)", c["ours"], f"{1e3 * ours_pp:.1f} ms median in a worker; "
                 f"{t['relpose_batch_wall_s'] / n * 1e3:.0f} ms wall incl. start-up"),
             row("COLMAP verification", c["colmap"], f"{colmap_pp * 1e3:.1f} ms wall (verify_matches, 2 threads)"),
             "", f"Posed by relpose_batch: {c['ours_all'].get('n', 0)}/{n} (certified {c['certified']}/{n} = "
             f"{100 * c['certified'] / max(1, n):.0f}%); COLMAP poses {c['colmap_all'].get('n', 0)}/{n}. "
             f"Our status counts: {', '.join(f'{k} {v}' for k, v in s['by_status'].items())}.", "",
             "| our status / COLMAP config | pairs |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in sorted(c["labels"].items(), key=lambda kv: -kv[1])]
    lines += ["", *mapping_markdown(rep["mapping"]),
              "", f"Timings: SIFT extraction {t['extract_s']:.1f} s, exhaustive matching + COLMAP verification "
              f"{t['match_and_verify_s']:.1f} s, COLMAP verification alone {t['colmap_verify_s']:.2f} s, "
              f"relpose_batch {t['relpose_batch_wall_s']:.1f} s wall (process start and pool start-up included)."]
    if "load_average" in rep:
        lines += ["", f"Load average of the machine (2 cores, shared) at the start / end of the run: "
                  f"{rep['load_average'][0]:.1f} / {rep['load_average'][1]:.1f}; times scale with it."]
    return "\n".join(lines)


def plot(cmp: dict, path, mapping: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pp = [e for e in cmp["per_pair"] if "ours_rot" in e and "colmap_rot" in e]
    if not pp:
        return
    fig, ax = plt.subplots(1, 3 if mapping else 2, figsize=(16.5 if mapping else 11, 4.5))
    for cert, mk, lab in ((True, "o", "certified"), (False, "x", "not certified")):
        sel = [e for e in pp if e["certified"] == cert]
        ax[0].scatter([e["colmap_rot"] for e in sel], [e["ours_rot"] for e in sel], marker=mk, label=lab, s=18)
    lim = max([1e-2] + [max(e["colmap_rot"], e["ours_rot"]) for e in pp]) * 1.2
    ax[0].plot([1e-3, lim], [1e-3, lim], "k:", lw=1)
    ax[0].set(xscale="log", yscale="log", xlabel="COLMAP rotation error (deg)",
              ylabel="relpose_batch rotation error (deg)",
              title="rotation error vs TUM ground truth, per pair")
    ax[0].legend()
    base = [e["baseline_m"] for e in pp]
    ax[1].scatter(base, [e["colmap_rot"] for e in pp], s=14, label="COLMAP")
    ax[1].scatter(base, [e["ours_rot"] for e in pp], s=14, marker="x", label="relpose_batch")
    ax[1].set(yscale="log", xlabel="ground-truth baseline (m)", ylabel="rotation error (deg)",
              title="error vs baseline")
    ax[1].legend()
    if mapping:
        mapping_plot(mapping, ax[2])
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
