"""COLMAP's incremental mapper on two verifications of the same matches, against TUM ground truth.

    .venv/bin/python experiments/colmap_mapping.py WORK_DIR SEQ_DIR

WORK_DIR is the folder `colmap_fr1_xyz.py --out` leaves (colmap.db: COLMAP's own
two_view_geometries, relpose.db: ours, images/); colmap_fr1_xyz.py calls `map_both` itself.
All runs use the same mapper options (`mapper_options`, reasons there), in two ways: the mapper as
is (`pycolmap.incremental_mapping`, which re-estimates the initial pair's pose from its inlier
matches with COLMAP's own E/F/H estimator, so the stored two-view poses are not used), and seeded
(`seed_from_stored_pose`: the same initial pair, posed by the database's stored two-view pose, then
the same pipeline continues). Each reconstruction is scored by registered images, points, mean
reprojection error, wall time, and against ground truth: camera rotations after a similarity
alignment (`align_similarity`), the aligned centres' error (ATE RMSE), and the relative rotations
of all pairs of registered images (no alignment).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from itertools import combinations
from pathlib import Path

import numpy as np

from relpose_ros.data.tum import load_sequence

# COLMAP's initial-pair threshold on the median triangulation angle is 16 deg; the widest pairs of
# this data reach about 10 deg (baselines <= 0.4 m at 1-2 m depth), and COLMAP's own fallback halves
# it to 8 deg after two failed rounds: start there, so neither run spends those futile rounds.
INIT_MIN_TRI_ANGLE_DEG = 8.0


def mapper_options(pycolmap, camera_params):
    """IncrementalPipelineOptions for a calibrated camera, COLMAP's defaults otherwise:
    - intrinsics fixed in bundle adjustment (the known calibration both verifications used);
    - max_extra_param above the largest |distortion| coefficient: COLMAP's triangulator skips a
      camera whose extra parameters exceed it (bogus-camera guard, default 1) and freiburg1 has
      k3 = 1.16, so with the default no point is ever triangulated and every initial pair fails;
    - init_min_tri_angle INIT_MIN_TRI_ANGLE_DEG;
    - a fixed seed and one thread: COLMAP's initial-pair search runs candidate pairs on a thread
      pool and takes the first that passes, so with threads the chosen pair (and the model) varies."""
    opts = pycolmap.IncrementalPipelineOptions()
    opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    extra = np.abs(np.asarray(camera_params, float)[4:]) if len(camera_params) > 4 else np.zeros(1)
    opts.max_extra_param = max(opts.max_extra_param, 1.5 * float(extra.max(initial=0.0)))
    opts.mapper.init_min_tri_angle = INIT_MIN_TRI_ANGLE_DEG
    opts.random_seed = 0
    opts.num_threads = 1
    return opts


def options_summary(opts) -> dict:
    return {"max_extra_param": opts.max_extra_param, "init_min_tri_angle": opts.mapper.init_min_tri_angle,
            "init_min_num_inliers": opts.mapper.init_min_num_inliers, "min_num_matches": opts.min_num_matches,
            "ba_refine_intrinsics": False, "min_model_size": opts.min_model_size,
            "filter_min_tri_angle": opts.mapper.filter_min_tri_angle, "random_seed": opts.random_seed}


def run_mapper(pycolmap, db, images, folder: Path, opts):
    """(largest reconstruction or None, number of models, wall seconds)."""
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    recs = pycolmap.incremental_mapping(str(db), str(images), str(folder), options=opts)
    wall = time.perf_counter() - t0
    best = max(recs.values(), key=lambda r: r.num_reg_images(), default=None)
    return best, len(recs), wall


def seed_from_stored_pose(pycolmap, db_path, folder: Path, opts, pair=None) -> dict:
    """COLMAP's initialization (IncrementalPipeline::InitializeReconstruction) with one change: the
    initial pair's pose is the verification's stored cam2_from_cam1 (two_view_geometries qvec/tvec),
    not the mapper's own re-estimate from the inlier matches. The pair is `pair`, else the one
    COLMAP's find_initial_image_pair picks. Writes the two-view model to folder; returns the pair."""
    db = pycolmap.Database.open(str(db_path))
    cache_opts = pycolmap.DatabaseCacheOptions()
    cache_opts.min_num_matches, cache_opts.ignore_watermarks = opts.min_num_matches, opts.ignore_watermarks
    mapper = pycolmap.IncrementalMapper(pycolmap.DatabaseCache.create(db, cache_opts))
    mopts = opts.get_mapper()
    rec = pycolmap.Reconstruction()
    mapper.begin_reconstruction(rec)
    if pair is None:
        found = mapper.find_initial_image_pair(mopts, -1, -1)
        if found is None:
            mapper.end_reconstruction(True)
            db.close()
            return {"error": "no initial pair"}
        (i1, i2), reestimated = found
    else:
        (i1, i2), reestimated = pair, mapper.estimate_initial_two_view_geometry(mopts, *pair)
    stored = db.read_two_view_geometry(i1, i2).cam2_from_cam1
    mapper.register_initial_image_pair(mopts, i1, i2, stored)
    for i in (i1, i2):  # the pipeline's triangulation options: the pose is given, not tested
        mapper.triangulate_image(opts.get_triangulation(), i)
    mapper.adjust_global_bundle(mopts, opts.get_global_bundle_adjustment())
    rec.normalize()
    mapper.filter_points(mopts)
    mapper.filter_frames(mopts)
    if rec.num_points3D() < mopts.abs_pose_min_num_inliers:
        mapper.end_reconstruction(True)
        db.close()
        return {"error": f"{rec.num_points3D()} points after the seed's bundle adjustment"}
    mapper.end_reconstruction(False)
    folder.mkdir(parents=True, exist_ok=True)
    rec.write(str(folder))
    apart = None if reestimated is None else _angle_deg(stored.rotation.matrix().T @ reestimated.rotation.matrix())
    names = (db.read_image(i1).name, db.read_image(i2).name)
    db.close()
    return {"pair": (i1, i2), "names": names, "stored_vs_reestimated_deg": apart, "points": rec.num_points3D(),
            "stored_R": stored.rotation.matrix()}


def map_both(pycolmap, work: Path, seq, frame_of_name: dict, camera_params) -> dict:
    """The mapper on COLMAP's and on our two_view_geometries with one set of options, scored:
    "default" is pycolmap.incremental_mapping as is (it re-estimates the initial pair itself);
    "seeded" continues the same pipeline from the initial pair posed by the stored two-view pose,
    on the same pair for both (the one COLMAP's rule picks on COLMAP's database)."""
    opts = mapper_options(pycolmap, camera_params)
    out = {"options": options_summary(opts), "images": len(frame_of_name)}
    pair = None
    for who, db in (("colmap", work / "colmap.db"), ("relpose", work / "relpose.db")):
        rec, models, wall = run_mapper(pycolmap, db, work / "images", work / f"sparse_{who}", opts)
        out[who] = {"models": models, "wall_s": wall, **score(rec, seq, frame_of_name)}
        t0 = time.perf_counter()
        seed = seed_from_stored_pose(pycolmap, db, work / f"seed_{who}", opts, pair)
        pair = pair or seed.get("pair")
        if "stored_R" in seed:  # the stored pose of the initial pair vs ground truth (R_c = R^T)
            f1, f2 = (frame_of_name[n] for n in seed["names"])
            seed["stored_rot_err_deg"] = _angle_deg(seed.pop("stored_R") @ seq.relative_pose(f1, f2)[:3, :3])
        entry = {"seed": seed}
        if "error" not in seed:
            opts_c = mapper_options(pycolmap, camera_params)
            folder = work / f"sparse_seeded_{who}"
            folder.mkdir(parents=True, exist_ok=True)
            recs = pycolmap.incremental_mapping(str(db), str(work / "images"), str(folder), options=opts_c,
                                                input_path=str(work / f"seed_{who}"))
            rec = max(recs.values(), key=lambda r: r.num_reg_images(), default=None)
            entry.update(models=len(recs), **score(rec, seq, frame_of_name))
        entry["wall_s"] = time.perf_counter() - t0
        out[f"{who}_seeded"] = entry
    return out


# ------------------------------------------------------------------------------------- scoring
def _angle_deg(R) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def align_similarity(R_est, c_est, R_gt, c_gt):
    """Similarity (s, Ra, t) taking the reconstruction to the ground truth: Ra = argmin sum
    |R_gt_i - Ra R_est_i|_F^2 over the camera-to-world rotations (the SVD projection of
    sum R_gt_i R_est_i^T), then s, t by least squares on the centres. The rotation comes from the
    orientations because these camera centres are nearly collinear (a Sim3 from centres alone,
    Umeyama, leaves the rotation about the motion line undetermined)."""
    U, _, Vt = np.linalg.svd(np.einsum("kij,klj->il", R_gt, R_est))
    Ra = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    a, b = c_est - c_est.mean(0), c_gt - c_gt.mean(0)
    s = float(np.sum(b * (a @ Ra.T)) / np.sum(a * a))
    return s, Ra, c_gt.mean(0) - s * Ra @ c_est.mean(0)


def score(rec, seq, frame_of_name: dict) -> dict:
    """Registered images, points, reprojection error and errors against the ground truth."""
    if rec is None or rec.num_reg_images() == 0:
        return {"registered": 0, "points": 0}
    regs = [im for im in rec.images.values() if im.has_pose]
    frames = [frame_of_name[im.name] for im in regs]
    R_wc = np.array([im.cam_from_world().rotation.matrix().T for im in regs])  # camera-to-world
    c = np.array([im.projection_center() for im in regs])
    G = seq.T_wc[frames]
    res = {"registered": len(regs), "points": rec.num_points3D(),
           "mean_reproj_px": float(rec.compute_mean_reprojection_error()),
           "mean_track_length": float(rec.compute_mean_track_length()), "frames": frames}
    rel = [_angle_deg((R_wc[i].T @ R_wc[j]).T @ (G[i, :3, :3].T @ G[j, :3, :3]))
           for i, j in combinations(range(len(regs)), 2)]
    res["rel_rot_pairs"] = len(rel)
    if rel:
        res["rel_rot_median_deg"], res["rel_rot_p90_deg"] = float(np.median(rel)), float(np.percentile(rel, 90))
        res["rel_rot_max_deg"] = float(np.max(rel))
    if len(regs) >= 3:
        s, Ra, ta = align_similarity(R_wc, c, G[:, :3, :3], G[:, :3, 3])
        abs_rot = [_angle_deg(G[k, :3, :3].T @ Ra @ R_wc[k]) for k in range(len(regs))]
        ate = np.linalg.norm((s * (Ra @ c.T)).T + ta - G[:, :3, 3], axis=1)
        res.update(abs_rot_median_deg=float(np.median(abs_rot)), abs_rot_max_deg=float(np.max(abs_rot)),
                   ate_rmse_cm=float(100 * np.sqrt(np.mean(ate ** 2))), abs_rot_deg=abs_rot)
    return res


# ------------------------------------------------------------------------------------- report
RUNS = (("colmap", "COLMAP verification", "as is"), ("relpose", "relpose_batch", "as is"),
        ("colmap_seeded", "COLMAP verification", "seeded by the stored pose"),
        ("relpose_seeded", "relpose_batch", "seeded by the stored pose"))


def markdown(m: dict) -> list[str]:
    o = m["options"]
    lines = [f"Mapper options, the same for every run: intrinsics fixed, `max_extra_param` "
             f"{o['max_extra_param']:.2f}, `init_min_tri_angle` {o['init_min_tri_angle']:g} deg, COLMAP's "
             f"defaults otherwise (`init_min_num_inliers` {o['init_min_num_inliers']}, `min_num_matches` "
             f"{o['min_num_matches']}, `filter_min_tri_angle` {o['filter_min_tri_angle']:g} deg), seed "
             f"{o['random_seed']}.", "",
             "| two_view_geometries from | mapper | initial pair (its stored pose vs truth; vs COLMAP's re-estimate) | "
             "registered | "
             "points | mean reproj. (px) | track length | abs. rot. err. median / max (deg) | ATE RMSE (cm) | "
             "rel. rot. err. median / p90 (deg) | wall |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, name, how in RUNS:
        r = m.get(key)
        if r is None:
            continue
        seed = r.get("seed", {})
        init = ("" if not seed else seed["error"] if "error" in seed else
                f"#{seed['pair'][0]}-#{seed['pair'][1]}: stored pose {seed['stored_rot_err_deg']:.2f} deg from ground "
                f"truth; {_apart(seed['stored_vs_reestimated_deg'])}")
        if not r.get("registered"):
            lines.append(f"| {name} | {how} | {init} | 0/{m['images']} | 0 | | | | | | {r['wall_s']:.1f} s |")
            continue
        ab = f"{r['abs_rot_median_deg']:.3f} / {r['abs_rot_max_deg']:.3f}" if "abs_rot_median_deg" in r else ""
        ate = f"{r['ate_rmse_cm']:.2f}" if "ate_rmse_cm" in r else ""
        lines.append(f"| {name} | {how} | {init} | {r['registered']}/{m['images']} ({r['models']} model"
                     f"{'s' if r['models'] != 1 else ''}) | {r['points']} | {r['mean_reproj_px']:.3f} | "
                     f"{r['mean_track_length']:.2f} | {ab} | {ate} | {r['rel_rot_median_deg']:.3f} / "
                     f"{r['rel_rot_p90_deg']:.3f} | {r['wall_s']:.1f} s |")
    return lines


def _apart(deg) -> str:
    return "COLMAP's re-estimate fails its checks" if deg is None else f"{deg:.2f} deg apart"


def plot_axes(m: dict, ax) -> None:
    """Per-image absolute rotation error (after the alignment) of every reconstruction, by frame."""
    for (key, name, how), mk, ls, ms in zip(RUNS, ("o", "x", "s", "^"), ("-", "--", ":", "-"), (7, 7, 4, 4)):
        r = m.get(key, {})
        if "abs_rot_deg" in r:
            order = np.argsort(r["frames"])
            ax.plot(np.asarray(r["frames"])[order], np.asarray(r["abs_rot_deg"])[order], marker=mk, ms=ms, ls=ls,
                    lw=1, mfc="none", label=f"{name}, {how} ({r['registered']}/{m['images']} registered)")
    ax.set(yscale="log", xlabel="TUM frame index", ylabel="camera rotation error (deg)",
           title="mapper vs ground truth (similarity-aligned)")
    ax.set_ylim(min(ax.get_ylim()[0], 0.1) / 10, None)  # room for the legend below the curves
    ax.legend(fontsize=7, loc="lower left", framealpha=0.7)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("work", help="folder left by colmap_fr1_xyz.py --out")
    p.add_argument("seq", help="TUM sequence folder")
    a = p.parse_args(argv)
    import pycolmap

    from relpose_ros.batch.colmap_db import ColmapDatabase

    work, seq = Path(a.work), load_sequence(a.seq)
    index = {Path(img).name: k for k, img in enumerate(seq.images)}
    with ColmapDatabase(work / "colmap.db") as db:
        names = [db.name_of(i) for i in db.images]
        params = next(iter(db.cameras.values())).params
    m = map_both(pycolmap, work, seq, {n: index[n] for n in names}, params)
    print("\n".join(markdown(m)))
    (work / "mapping.json").write_text(json.dumps(m, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
