"""How well does TUM freiburg1_xyz's ground truth explain its own images? (diagnostic)

    .venv/bin/python experiments/tum_reference.py --data SEQ --plot docs/tum_reference.png
        # SEQ: the TUM sequence folder rgbd_dataset_freiburg1_xyz (rgb.txt, groundtruth.txt, rgb/)

Measures the reference, not an estimator, on the recorder's raw matches (relpose_ros.data.tum.match_pairs,
what `relpose_record_tum --step K` writes):

1. Error against motion: per pair step K, the median rotation error of ours (`ransac`, method auto),
   OpenCV USAC_ACCURATE and classic RANSAC (+ recoverPose), next to the median ground-truth rotation.
2. Fit to the images (step --step): the median epipolar residual, in pixels, of the matches our
   consensus set keeps, under our pose, OpenCV's pose and the ground-truth pose. A reference that
   were exact would fit them about as well as the estimates (5 fitted parameters against hundreds
   of matches).
3. Precision of our estimate: rms rotation change over --bootstrap resamplings of each consensus set
   (solve_relative_pose, method auto, on the resampled inliers).
4. Time alignment without any estimator: the ground truth interpolated at image stamp + offset,
   scored only by its truncated epipolar fit to all matches (MSAC cost at --fit-threshold px), next
   to the rotation errors of the three estimators against it.
5. With --alternatives, other explanations of the misfit, each scored at step --step:
   a fixed hand-eye rotation X (ground truth X R Xᵀ) fitted to our step-1 estimates; the ground
   truth smoothed by local polynomials; a rolling-shutter time per image row for the ground-truth
   poses of each match; a radial correction x (1 + k r²) of the bearings before our solve.

Nothing here feeds back into a solve or into the acceptance figure (relpose_bench tum-raw).
"""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from relpose_ros.bench.methods import make_opencv
from relpose_ros.core import solve_relative_pose
from relpose_ros.data import tum
from relpose_ros.data.features import epipolar_error_deg
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.robust.options import RobustOptions

OPENCV = ("opencv", "opencv-ransac")


def ransac(f1, f2):
    """Our robust solve as the figures use it: robust="ransac", method auto, sampling seed 0."""
    return solve_relative_pose(f1, f2, robust="ransac", robust_options=RobustOptions(seed=0))


def estimate_all(frames, cv_threshold: float) -> dict:
    """name -> list of (R, t) per frame, plus our consensus masks under "inliers"."""
    ours = [ransac(f.f1, f.f2) for f in frames]
    out = {"ours": [(r.R, r.t) for r in ours], "inliers": [r.inliers for r in ours]}
    for name in OPENCV:
        m = make_opencv(name, cv_threshold)
        out[name] = [(o.R, o.t) for o in (m.run(f.f1, f.f2) for f in frames)]
    return out


def error_against_motion(seq, camera, steps, cv_threshold):
    """Rows (step, pairs, gt rotation median, {name: median rotation error})."""
    rows = []
    for k in steps:
        pairs = tum.frame_pairs(len(seq.stamps), k)
        frames = tum.match_pairs(seq, camera, pairs)
        est = estimate_all(frames, cv_threshold)
        med = {n: float(np.median([rotation_angle_deg(R, f.R) for (R, _), f in zip(est[n], frames)]))
               for n in ("ours",) + OPENCV}
        gt_rot = float(np.median([rotation_angle_deg(f.R, np.eye(3)) for f in frames]))
        rows.append((k, len(frames), gt_rot, med))
        print(f"step {k}: {len(frames)} pairs, ground-truth rotation median {gt_rot:.2f} deg; rotation error "
              + ", ".join(f"{n} {v:.3f}" for n, v in med.items()))
    return rows


def residual_px(f, R, t, mask, focal):
    return float(np.median(np.radians(epipolar_error_deg(f.f1[mask], f.f2[mask], R, t))) * focal)


def fit_to_images(frames, est, focal):
    """Median over pairs of the per-pair median residual (px) on our consensus set."""
    fits = {n: [residual_px(f, R, t, m, focal) for (R, t), f, m in zip(est[n], frames, est["inliers"])]
            for n in ("ours",) + OPENCV}
    fits["ground truth"] = [residual_px(f, f.R, f.t, m, focal) for f, m in zip(frames, est["inliers"])]
    print("median epipolar residual of our consensus matches (px): "
          + ", ".join(f"{n} {np.median(v):.3f}" for n, v in fits.items()))
    return fits


def bootstrap_spread(frames, est, draws: int, seed: int = 0):
    """Per pair: rms rotation change (deg) of the certified solve over resampled consensus sets."""
    rng = np.random.default_rng(seed)
    spread = []
    for f, m, (R, _) in zip(frames, est["inliers"], est["ours"]):
        idx = np.flatnonzero(m)
        d = [rotation_angle_deg(solve_relative_pose(f.f1[s], f.f2[s]).R, R)
             for s in (rng.choice(idx, len(idx)) for _ in range(draws))]
        spread.append(float(np.sqrt(np.mean(np.square(d)))))
    s = np.asarray(spread)
    print(f"bootstrap ({draws} draws): rms rotation change per pair median {np.median(s):.3f} deg, "
          f"p90 {np.percentile(s, 90):.3f}, max {s.max():.3f}")
    return s


def time_alignment(seq, pairs, frames, est, offsets, threshold_px, focal):
    """Rows (offset s, ground-truth MSAC cost, {name: median rotation error})."""
    gt = np.loadtxt(Path(seq.folder) / "groundtruth.txt", comments="#")
    th = threshold_px / focal
    rows = []
    for off in offsets:
        T = tum.interpolate_poses(gt, seq.stamps + off)
        rel = [np.linalg.inv(T[i]) @ T[j] for i, j in pairs]
        cost = np.mean([np.mean(np.minimum(np.radians(epipolar_error_deg(f.f1, f.f2, X[:3, :3], X[:3, 3])), th) ** 2)
                        / th ** 2 for f, X in zip(frames, rel)])
        med = {n: float(np.median([rotation_angle_deg(R, X[:3, :3]) for (R, _), X in zip(est[n], rel)]))
               for n in ("ours",) + OPENCV}
        rows.append((off, float(cost), med))
        print(f"offset {1e3 * off:+5.1f} ms: ground-truth MSAC cost {cost:.4f}; rotation error "
              + ", ".join(f"{n} {v:.3f}" for n, v in med.items()))
    return rows


def hand_eye_check(seq, camera, frames):
    """Fit X on step-1 pairs (our estimates), report step-(--step) errors against X R_gt Xᵀ."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    fit = tum.match_pairs(seq, camera, tum.frame_pairs(len(seq.stamps), 1))
    Rs = [ransac(f.f1, f.f2).R for f in fit]

    def resid(x, Rs, gts):
        X = Rotation.from_rotvec(x).as_matrix()
        return np.concatenate([Rotation.from_matrix(R.T @ X @ G @ X.T).as_rotvec() for R, G in zip(Rs, gts)])

    x = least_squares(resid, np.zeros(3), args=(Rs, [f.R for f in fit]), loss="soft_l1", f_scale=5e-3).x
    X = Rotation.from_rotvec(x).as_matrix()
    ours = [ransac(f.f1, f.f2).R for f in frames]
    e = np.median([rotation_angle_deg(R, X @ f.R @ X.T) for R, f in zip(ours, frames)])
    print(f"hand-eye rotation fitted on step 1: {np.degrees(np.linalg.norm(x)):.2f} deg; "
          f"ours against X R_gt Xᵀ: median {e:.3f} deg")


def smoothed_poses(gt, stamps, half_s, degree=2):
    """Camera-to-world at stamps from a local polynomial fit of the ground truth within ±half_s."""
    from scipy.spatial.transform import Rotation

    out = np.tile(np.eye(4), (len(stamps), 1, 1))
    for k, t in enumerate(stamps):
        g = gt[np.abs(gt[:, 0] - t) <= half_s]
        R0 = Rotation.from_quat(g[np.argmin(np.abs(g[:, 0] - t)), 4:8])
        A = np.vander(g[:, 0] - t, degree + 1)
        rv = np.linalg.lstsq(A, (R0.inv() * Rotation.from_quat(g[:, 4:8])).as_rotvec(), rcond=None)[0][-1]
        out[k, :3, :3] = (R0 * Rotation.from_rotvec(rv)).as_matrix()
        out[k, :3, 3] = np.linalg.lstsq(A, g[:, 1:4], rcond=None)[0][-1]
    return out


def per_match_residual_px(f, Ti, Tj, focal):
    """Median epipolar residual (px) of f's matches, each under its own pair of poses Ti[n], Tj[n]."""
    T = np.linalg.inv(Ti) @ Tj
    g = np.einsum("nab,nb->na", T[:, :3, :3], f.f2)
    n = np.cross(T[:, :3, 3], g)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return float(np.median(np.abs(np.einsum("na,na->n", f.f1, n))) * focal)


def smoothing_check(seq, pairs, frames, est, focal):
    gt = np.loadtxt(Path(seq.folder) / "groundtruth.txt", comments="#")
    for half in (0.02, 0.05, 0.1, 0.15):
        T = smoothed_poses(gt, seq.stamps, half)
        rel = [np.linalg.inv(T[i]) @ T[j] for i, j in pairs]
        res = np.median([residual_px(f, X[:3, :3], X[:3, 3], m, focal) for f, X, m in zip(frames, rel, est["inliers"])])
        e = np.median([rotation_angle_deg(R, X[:3, :3]) for (R, _), X in zip(est["ours"], rel)])
        print(f"ground truth smoothed ±{1e3 * half:.0f} ms: residual {res:.3f} px, ours {e:.3f} deg")


def rolling_shutter_check(seq, pairs, frames, camera, focal):
    gt = np.loadtxt(Path(seq.folder) / "groundtruth.txt", comments="#")
    row = lambda f: f[:, 1] / f[:, 2] * camera.fy + camera.cy - 240.0  # noqa: E731 (rows from the centre)
    for tau in (0.0, 40e-6, 69e-6, 80e-6):
        for off in (-0.01, 0.0):
            res = np.median([per_match_residual_px(
                f, tum.interpolate_poses(gt, seq.stamps[i] + off + tau * row(f.f1)),
                tum.interpolate_poses(gt, seq.stamps[j] + off + tau * row(f.f2)), focal)
                for (i, j), f in zip(pairs, frames)])
            print(f"rolling shutter {1e6 * tau:.0f} us/row, offset {1e3 * off:+.0f} ms: "
                  f"ground-truth residual (all matches) {res:.3f} px")


def radial_check(frames):
    def warp(f, k):
        x = f[:, :2] / f[:, 2:]
        g = np.hstack([x * (1 + k * (x ** 2).sum(1, keepdims=True)), np.ones((len(x), 1))])
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    for k in (-0.06, -0.03, 0.0, 0.03, 0.06):
        e = [rotation_angle_deg(ransac(warp(f.f1, k), warp(f.f2, k)).R, f.R) for f in frames]
        print(f"radial correction k {k:+.2f}: ours median {np.median(e):.3f} deg")


def plot(path, motion_rows, align_rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.8))
    steps = [r[0] for r in motion_rows]
    for n in ("ours",) + OPENCV:
        a.plot(steps, [r[3][n] for r in motion_rows], "o-", label=n)
    a.plot(steps, [0.25 * r[2] for r in motion_rows], "k--", label="ground-truth rotation / 4")
    a.axhline(0.5, color="r", lw=0.8, label="0.5 deg target (step 5)")
    a.set(xlabel="pair step (frames)", ylabel="median rotation error (deg)", title="error grows with the motion")
    a.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    offs = [1e3 * r[0] for r in align_rows]
    for n in ("ours",) + OPENCV:
        b.plot(offs, [r[2][n] for r in align_rows], "o-", label=f"{n} rotation error")
    b.set(xlabel="ground truth sampled at image stamp + offset (ms)", ylabel="median rotation error (deg)")
    c = b.twinx()
    c.plot(offs, [r[1] for r in align_rows], "k:", label="ground-truth fit to the matches (MSAC cost)")
    c.set_ylabel("ground-truth MSAC cost (no estimator)")
    handles = b.get_legend_handles_labels()[0] + c.get_legend_handles_labels()[0]
    b.legend(handles, [h.get_label() for h in handles], fontsize=7, ncol=2, loc="upper center",
             bbox_to_anchor=(0.5, -0.16))
    b.set_title("time alignment: estimators vs the images alone")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="TUM sequence folder (rgb.txt, groundtruth.txt, rgb/)")
    p.add_argument("--steps", type=int, nargs="+", default=[1, 2, 3, 5, 8])
    p.add_argument("--step", type=int, default=5, help="pair step of parts 2-4")
    p.add_argument("--cv-threshold", type=float, default=1.5e-3)
    p.add_argument("--bootstrap", type=int, default=20)
    p.add_argument("--offsets-ms", type=float, nargs="+", default=list(np.arange(-30.0, 12.5, 2.5)))
    p.add_argument("--fit-threshold", type=float, default=2.0, help="px, ground-truth MSAC cost")
    p.add_argument("--plot", help="PNG path")
    p.add_argument("--alternatives", action="store_true", help="part 5 (about 1 min more)")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    with threadpool_limits(1):  # matrices here are at most 40x40: threads only add overhead
        run(a)
    return 0


def run(a) -> None:
    seq = tum.load_sequence(a.data)
    camera = tum.camera_for(a.data)
    focal = 0.5 * (camera.fx + camera.fy)
    print("# 1. error against motion")
    motion = error_against_motion(seq, camera, a.steps, a.cv_threshold)
    pairs = tum.frame_pairs(len(seq.stamps), a.step)
    frames = tum.match_pairs(seq, camera, pairs)
    est = estimate_all(frames, a.cv_threshold)
    print(f"# 2. fit to the images, step {a.step}")
    fit_to_images(frames, est, focal)
    print(f"# 3. precision of our estimate, step {a.step}")
    bootstrap_spread(frames, est, a.bootstrap)
    print(f"# 4. time alignment of the ground truth, step {a.step}")
    align = time_alignment(seq, pairs, frames, est, [1e-3 * o for o in a.offsets_ms], a.fit_threshold, focal)
    if a.plot:
        plot(a.plot, motion, align)
    if a.alternatives:
        print(f"# 5. other explanations, step {a.step}")
        hand_eye_check(seq, camera, frames)
        smoothing_check(seq, pairs, frames, est, focal)
        rolling_shutter_check(seq, pairs, frames, camera, focal)
        radial_check(frames)


if __name__ == "__main__":
    raise SystemExit(main())
