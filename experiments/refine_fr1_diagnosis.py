"""Why does the Sampson refinement move fr1_xyz poses away from ground truth? (diagnostic)

    .venv/bin/python experiments/refine_fr1_diagnosis.py --data SEQ --bags BAG [BAG ...] \
        [--focal-px 517] [--plot docs/accuracy_run/fr1_refinement_diagnosis.png]
        # SEQ: the TUM rgbd_dataset_freiburg1_xyz folder; BAG: relpose_record_tum --step K bags of it

Every solve is solve_relative_pose(robust="ransac", focal_px, threshold 1 px), scored per pair
against the bag's ground truth (rotation / t-direction medians, pose AUC@5/10/20).

1. The refinement stage re-run one change at a time from the certified optimum of the default
   solve (local/sampson.py refine_best on a support re-selected like local/refinement.py): starts,
   support, loss, metric, the algebraic cost's weighting of pairs near the epipoles (weights D, or
   those pairs left out), and started at refine=None's pose and at the ground truth. Also the robust
   Sampson cost of each pose on the refinement's support: if the ground-truth-started refinement
   ends where the default one does, the optimizer is not the limit, the geometric optimum of these
   matches is.
2. Undistortion: bearings -> freiburg1 pixels (plumb_bob forward model) -> bearings round trip,
   the pixel range, and the refined pose's Sampson error near the image centre and at the border
   (a missing or wrong radial model leaves a border excess).
3. Ground-truth time alignment: the ground truth interpolated at image stamp + offset, both
   published poses scored against it.
4. Simulation on the sequence's own ground-truth trajectory: 600 random points at 0.8-2.5 m per
   pair, 0.2 px noise, no outliers, projected with a global shutter, a rolling shutter (row time =
   stamp + tau (v - 240)) on the ground-truth motion or on constant-velocity motion between the two
   stamps, or with a radial term the bearings do not undo, with the camera as recorded (mostly
   forward motion) or turned 90 deg on the same body (the same motion sideways in the camera frame);
   both published poses scored against the ground truth at the stamps, and the median angle of
   their translation lines to the optical axis.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from relpose_ros.bench.metrics import direction_error_deg, pose_auc, rotation_error_deg
from relpose_ros.core import solve_relative_pose
from relpose_ros.data import tum
from relpose_ros.data.bags import read_matches_bag
from relpose_ros.local.refinement import SUPPORT_FACTOR, translation_starts
from relpose_ros.local.sampson import geometric_cost, refine_best, residuals

OFFSETS_MS = (-30.0, -20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0)
NONE, REFINED = "refine=None (today)", "refined (default)"
FIXED, GT_START = "support fixed (no re-selection)", "started at ground truth (support fixed)"


# ----------------------------------------------------------------------------------- scoring
def errors(R, t, R_gt, t_gt):
    er, et = rotation_error_deg(R, R_gt), direction_error_deg(t, t_gt)
    return er, et, max(er, et)


def axis_angle_deg(t) -> float:
    """Angle of the translation line to the optical axis (0: forward or backward motion)."""
    return float(np.degrees(np.arccos(min(1.0, abs(t[2]) / np.linalg.norm(t)))))


def summary(rows) -> str:
    """'rot med | t-dir med | AUC@5 / 10 / 20' of rows (rot, t, pose) in degrees."""
    r = np.asarray(rows, float)
    auc = " / ".join(f"{100 * x:.1f}" for x in pose_auc(r[:, 2]))
    return f"{np.median(r[:, 0]):.3f} | {np.median(r[:, 1]):.2f} | {auc}"


def published(f1, f2, f):
    """(refine=None result, default result) of the robust solve at focal f."""
    return (solve_relative_pose(f1, f2, robust="ransac", refine=None, focal_px=f),
            solve_relative_pose(f1, f2, robust="ransac", focal_px=f))


# ----------------------------------------------------------------------------------- 1. variants
def refine_on(f1, f2, starts, c, support, kind="huber", metric="angular", reselect=True, rounds=2,
              weights=None):
    """refine_best on `support`, re-selected at SUPPORT_FACTOR c from the refined pose while it
    changes (as local/refinement.py) when reselect."""
    fit = None
    for _ in range(rounds + 1):
        w = None if weights is None else weights[support]
        fit = refine_best(f1[support], f2[support], starts, c, w, kind, metric)
        new = np.abs(residuals(f1, f2, fit.R, fit.t, metric)) <= SUPPORT_FACTOR * c
        if not reselect or np.array_equal(new, support):
            break
        support, starts = new, [(fit.R, fit.t)]
    return fit.R, fit.t


def algebraic_factor(f1, f2, R, t):
    """D_i of the angular Sampson error (local/sampson.py): r_i^2 = D_i e_i^2, so weighting the
    Sampson cost by D (frozen at (R, t)) is the algebraic cost's weighting; D shrinks near the epipoles."""
    E = np.cross(t, R.T).T  # [t]x R
    g1, g2 = f2 @ E.T, f1 @ E
    r = np.einsum("ij,ij->i", f1, g1)
    D = np.einsum("ij,ij->i", g1, g1) + np.einsum("ij,ij->i", g2, g2) - 2.0 * r * r
    return D / np.mean(D)


def epipole_angle_deg(f1, f2, R, t):
    """Per pair, the smaller angle of f1 to the epipole line +-t (camera 1) and of f2 to +-R^T t."""
    a1 = np.abs(f1 @ t)
    a2 = np.abs(f2 @ (R.T @ t))
    return np.degrees(np.arccos(np.clip(np.maximum(a1, a2), 0.0, 1.0)))


def variants(fr, c, f):
    """(name -> (R, t), name -> robust Sampson cost on the certified pose's support) for one pair."""
    f1, f2 = fr.f1, fr.f2
    r0, r1 = published(f1, f2, f)
    out = {NONE: (r0.R, r0.t), REFINED: (r1.R, r1.t)}
    if not r1.refined:
        return out, {}
    Rc, tc = r1.R_certified, r1.t_certified
    out["certified start of the refinement"] = (Rc, tc)
    S = np.abs(residuals(f1, f2, Rc, tc)) <= SUPPORT_FACTOR * c
    tg = fr.t / np.linalg.norm(fr.t)
    cert = [(Rc, tc)]
    specs = {
        "certified start only": dict(starts=cert),
        "certified + t basins (no 5-point start)": dict(starts=cert + translation_starts(f1[S], f2[S], Rc)[1:]),
        "support = consensus set": dict(starts=cert, support=r1.inliers_certified, reselect=False),
        "support within 1 threshold": dict(starts=cert, support=np.abs(residuals(f1, f2, Rc, tc)) <= c,
                                           reselect=False),
        FIXED: dict(starts=cert, reselect=False),
        "squared loss": dict(starts=cert, kind="squared"),
        "cauchy loss": dict(starts=cert, kind="cauchy"),
        "pinhole metric": dict(starts=cert, metric="pinhole"),
        "started at refine=None pose": dict(starts=[(r0.R, r0.t)]),
        GT_START: dict(starts=[(fr.R, tg)], reselect=False),
        "weighted by the algebraic factor D (support fixed)": dict(starts=cert, reselect=False,
                                                                   weights=algebraic_factor(f1, f2, Rc, tc)),
        "pairs > 10 deg from the epipoles (support fixed)": dict(
            starts=cert, reselect=False, support=S & (epipole_angle_deg(f1, f2, Rc, tc) > 10.0)),
    }
    for name, kw in specs.items():
        out[name] = refine_on(f1, f2, kw["starts"], c, kw.get("support", S), kw.get("kind", "huber"),
                              kw.get("metric", "angular"), kw.get("reselect", True), weights=kw.get("weights"))
    poses = {k: out[k] for k in (FIXED, "certified start of the refinement", NONE, REFINED, GT_START)}
    poses["ground truth"] = (fr.R, tg)
    costs = {k: geometric_cost(f1[S], f2[S], R, t, c, None, "huber") for k, (R, t) in poses.items()}
    return out, costs


def poses_of(per_pose, name):
    return [o[name][0] for o in per_pose if name in o]


def part_variants(bags, f):
    c = 1.0 / f
    print("# 1. the refinement re-run one change at a time (from the default solve's certified optimum)")
    for bag in bags:
        frames = read_matches_bag(bag)
        per, costs, moved, per_pose, axis = {}, [], {}, [], {}
        for fr in frames:
            out, cst = variants(fr, c, f)
            costs.append(cst)
            per_pose.append(out)
            for name, (R, t) in out.items():
                per.setdefault(name, []).append(errors(R, t, fr.R, fr.t))
                moved.setdefault(name, []).append(rotation_error_deg(R, out[REFINED][0]))
                axis.setdefault(name, []).append(axis_angle_deg(t))
        print(f"\n## {Path(bag).name}: {len(frames)} pairs\n")
        gt_axis = np.median([axis_angle_deg(fr.t) for fr in frames])
        print(f"ground truth: t to the optical axis median {gt_axis:.1f} deg\n")
        print("| variant | rot med [deg] | t-dir med [deg] | AUC@5 / 10 / 20 [%] "
              "| rotation to the default refined pose, med [deg] | t to the optical axis, med [deg] |")
        print("|---|---|---|---|---|---|")
        for name, rows in per.items():
            print(f"| {name} | {summary(rows)} | {np.median(moved[name]):.3f} | {np.median(axis[name]):.1f} |")
        ok = [x for x in costs if x]
        ref = np.array([x[FIXED] for x in ok])
        print(f"\nrobust Sampson cost on the certified pose's support, relative to '{FIXED}' (same support and loss):")
        for k in [k for k in ok[0] if k != FIXED]:
            q = np.array([x[k] for x in ok]) / ref
            print(f"  {k}: median {np.median(q):.3f}, more than 0.1% below in {int(np.sum(q < 0.999))}/{len(q)}")
        d = [rotation_error_deg(a, b) for a, b in zip(poses_of(per_pose, GT_START), poses_of(per_pose, FIXED))]
        print(f"  rotation between '{GT_START}' and '{FIXED}': median {np.median(d):.3f} deg, "
              f"within 0.05 deg in {int(np.sum(np.array(d) < 0.05))}/{len(d)}")
        sys.stdout.flush()


# ----------------------------------------------------------------------------------- 2. undistortion
def part_undistortion(bags, f):
    print("\n# 2. undistortion (freiburg1 plumb_bob: k1 k2 p1 p2 k3 = "
          + " ".join(f"{d:g}" for d in tum.CAMERAS["freiburg1"].dist) + ")")
    model = tum.CAMERAS["freiburg1"].model()
    c = 1.0 / f
    for bag in bags:
        frames = read_matches_bag(bag)
        b = np.vstack([fr.f1 for fr in frames])
        px = model.project(b / b[:, 2:])
        back = model.bearings(px)
        xy = b[:, :2] / b[:, 2:]
        shift = np.linalg.norm((px - model.K[:2, 2]) / np.diag(model.K)[:2] - xy, axis=1) * f
        centre, border = [], []
        for fr in frames:
            r = solve_relative_pose(fr.f1, fr.f2, robust="ransac", focal_px=f)
            e = np.abs(residuals(fr.f1, fr.f2, r.R, r.t)) * f
            rad = np.linalg.norm(fr.f1[:, :2] / fr.f1[:, 2:], axis=1)
            keep = e <= SUPPORT_FACTOR * c * f
            centre.append(np.median(e[keep & (rad < 0.3)]))
            border.append(np.median(e[keep & (rad > 0.5)]))
        rt = np.degrees(np.max(np.arccos(np.clip(np.einsum("ij,ij->i", back, b), -1, 1))))
        print(f"{Path(bag).name}: pixels x {px[:, 0].min():.1f}..{px[:, 0].max():.1f}, y {px[:, 1].min():.1f}.."
              f"{px[:, 1].max():.1f}; round trip max {rt:.1e} deg; distortion correction median "
              f"{np.median(shift[np.linalg.norm(xy, axis=1) > 0.5]):.1f} px beyond r 0.5; refined |e| median "
              f"centre (r < 0.3) {np.median(centre):.3f} px, border (r > 0.5) {np.median(border):.3f} px")


# ----------------------------------------------------------------------------------- 3. time offsets
def part_offsets(seq, gt, bags, f):
    print("\n# 3. ground truth sampled at image stamp + offset")
    rows = {}
    for bag in bags:
        frames = read_matches_bag(bag)
        step = _step(seq, frames)
        pairs = tum.frame_pairs(len(seq.stamps), step)
        est = [published(fr.f1, fr.f2, f) for fr in frames]
        for off in OFFSETS_MS:
            T = tum.interpolate_poses(gt, seq.stamps + 1e-3 * off)
            rel = [np.linalg.inv(T[i]) @ T[j] for i, j in pairs]
            line = []
            for k, name in ((0, NONE), (1, REFINED)):
                e = [errors(r[k].R, r[k].t, X[:3, :3], X[:3, 3]) for r, X in zip(est, rel)]
                rows[(step, name, off)] = e
                line.append(f"{name}: {summary(e)}")
            print(f"step {step}, offset {off:+5.1f} ms: " + "; ".join(line))
    return rows


def _step(seq, frames) -> int:
    """The pair step of a bag recorded from seq (stamps of the second views)."""
    stamps = np.array([tum.stamp_ns(s) for s in seq.stamps])
    return int(np.searchsorted(stamps, frames[0].stamp_ns))


# ----------------------------------------------------------------------------------- 4. simulation
SIMULATIONS = (  # (label, rolling shutter [us/row], motion during the readout, radial error dk1, camera mount)
    ("global shutter", 0.0, "ground truth", 0.0, "as recorded"),
    ("rolling shutter 15 us/row", 15.0, "ground truth", 0.0, "as recorded"),
    ("rolling shutter 30 us/row", 30.0, "ground truth", 0.0, "as recorded"),
    ("rolling shutter 60 us/row", 60.0, "ground truth", 0.0, "as recorded"),
    ("rolling shutter 60 us/row, constant velocity", 60.0, "constant velocity", 0.0, "as recorded"),
    ("global shutter, radial error dk1 = 0.01", 0.0, "ground truth", 0.01, "as recorded"),
    ("global shutter, camera turned 90 deg (sideways motion)", 0.0, "ground truth", 0.0, "sideways"),
    ("rolling shutter 30 us/row, camera turned 90 deg", 30.0, "ground truth", 0.0, "sideways"),
    ("rolling shutter 60 us/row, camera turned 90 deg", 60.0, "ground truth", 0.0, "sideways"),
)
SIDEWAYS = np.array([[0.0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]])  # optical axis along body x


def mounted(poses_at, mount):
    """The trajectory of a camera fixed on the same body: as recorded, or turned 90 deg about its y
    axis (the sequence's mostly forward motion becomes sideways motion in the camera frame)."""
    return poses_at if mount == "as recorded" else (lambda times: poses_at(times) @ SIDEWAYS)


def trajectory(gt, seq, i, j, kind):
    """times -> (K, 4, 4) camera-to-world: the interpolated ground truth, or the constant-velocity
    motion (constant angular rate, linear position) through the poses at stamps i and j."""
    if kind == "ground truth":
        return lambda times: tum.interpolate_poses(gt, times)
    from scipy.spatial.transform import Rotation

    T1, T2 = tum.interpolate_poses(gt, seq.stamps[[i, j]])
    w = Rotation.from_matrix(T1[:3, :3].T @ T2[:3, :3]).as_rotvec()
    dt = seq.stamps[j] - seq.stamps[i]

    def at(times):
        s = (np.asarray(times) - seq.stamps[i]) / dt
        T = np.tile(np.eye(4), (len(s), 1, 1))
        T[:, :3, :3] = T1[:3, :3] @ Rotation.from_rotvec(s[:, None] * w).as_matrix()
        T[:, :3, 3] = T1[:3, 3] + s[:, None] * (T2[:3, 3] - T1[:3, 3])
        return T

    return at


def project_rs(poses_at, Xw, stamp, tau, cam, dk1):
    """Pixels of world points under a rolling shutter (row time stamp + tau (v - 240)), with a radial
    term x (1 + dk1 r^2) the bearings will not undo."""
    v = np.full(len(Xw), 240.0)
    for _ in range(6):  # fixed point: the row fixes the time, the time the pose, the pose the row
        T = poses_at(stamp + tau * (v - 240.0))
        Xc = np.einsum("nji,nj->ni", T[:, :3, :3], Xw - T[:, :3, 3])
        x = Xc[:, :2] / Xc[:, 2:]
        uv = x * (1.0 + dk1 * np.sum(x * x, axis=1, keepdims=True)) * [cam.fx, cam.fy] + [cam.cx, cam.cy]
        v = uv[:, 1]
    return uv, Xc[:, 2]


def simulated_pair(poses_at, seq, i, j, tau, dk1, cam, rng, n=600, sigma_px=0.2):
    """(f1, f2, T_ij at the stamps) for random points at 0.8-2.5 m seen by frames i, j."""
    T1, T2 = poses_at(seq.stamps[[i, j]])
    uv = rng.uniform([0, 0], [640, 480], (n, 2))
    x = np.column_stack([(uv - [cam.cx, cam.cy]) / [cam.fx, cam.fy], np.ones(n)])
    Xw = (x * rng.uniform(0.8, 2.5, (n, 1))) @ T1[:3, :3].T + T1[:3, 3]
    uv1, z1 = project_rs(poses_at, Xw, seq.stamps[i], tau, cam, dk1)
    uv2, z2 = project_rs(poses_at, Xw, seq.stamps[j], tau, cam, dk1)
    ok = (z1 > 0) & (z2 > 0) & np.all((uv2 > 0) & (uv2 < [640, 480]), axis=1)

    def bearings(p):
        b = np.column_stack([(p + rng.normal(0, sigma_px, p.shape) - [cam.cx, cam.cy]) / [cam.fx, cam.fy],
                             np.ones(len(p))])
        return b / np.linalg.norm(b, axis=1, keepdims=True)

    return bearings(uv1[ok]), bearings(uv2[ok]), np.linalg.inv(T1) @ T2


def part_simulation(seq, gt, steps, f, seed=0):
    print("\n# 4. simulation on the sequence's ground-truth motion (600 points at 0.8-2.5 m, 0.2 px noise, "
          "no outliers), scored against the ground truth at the stamps")
    cam, rows = tum.CAMERAS["freiburg1"], {}
    for label, tau, kind, dk1, mount in SIMULATIONS:
        rng = np.random.default_rng(seed)  # the same points and noise in every configuration
        for step in steps:
            e, axis = {NONE: [], REFINED: []}, {"ground truth": [], NONE: [], REFINED: []}
            for i, j in tum.frame_pairs(len(seq.stamps), step):
                poses_at = mounted(trajectory(gt, seq, i, j, kind), mount)
                f1, f2, X = simulated_pair(poses_at, seq, i, j, 1e-6 * tau, dk1, cam, rng)
                axis["ground truth"].append(axis_angle_deg(X[:3, 3]))
                for name, r in zip((NONE, REFINED), published(f1, f2, f)):
                    e[name].append(errors(r.R, r.t, X[:3, :3], X[:3, 3]))
                    axis[name].append(axis_angle_deg(r.t))
            rows.update({(step, k, label): v for k, v in e.items()})
            print(f"{label}, step {step}: " + "; ".join(f"{k}: {summary(v)}" for k, v in e.items())
                  + "; t to the optical axis med " + " / ".join(f"{np.median(v):.1f}" for v in axis.values())
                  + " deg (ground truth / refine=None / refined)", flush=True)
    return rows


# ----------------------------------------------------------------------------------- plot
def plot(path, offsets, simulated, steps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(17, 5.6))
    style = {NONE: "o-", REFINED: "s--"}
    labels = [s[0] for s in SIMULATIONS]
    for n_step, step in enumerate(steps):
        for name in (NONE, REFINED):
            kw = dict(color=f"C{n_step}", label=f"step {step}, {name}")
            x = [o for o in OFFSETS_MS if (step, name, o) in offsets]
            if x:
                ax[0].plot(x, [np.median(np.array(offsets[(step, name, o)])[:, 0]) for o in x], style[name], **kw)
            k = [n for n, lab in enumerate(labels) if (step, name, lab) in simulated]
            if k:
                ax[1].plot(k, [np.median(np.array(simulated[(step, name, labels[n])])[:, 0]) for n in k],
                           style[name], **kw)
                ax[2].plot(k, [100 * pose_auc(np.array(simulated[(step, name, labels[n])])[:, 2])[2] for n in k],
                           style[name], **kw)
    ax[0].set(xlabel="ground truth at image stamp + offset [ms]", ylabel="rotation error median [deg]",
              title="fr1_xyz raw matches against the ground truth")
    ax[1].set(ylabel="rotation error median [deg]", title="simulated on fr1_xyz's motion", yscale="log")
    ax[2].set(ylabel="pose AUC@20 [%]", title="simulated: pose AUC@20")
    for a in ax[1:]:
        a.set_xticks(range(len(labels)))
        a.set_xticklabels([lab.replace(", ", ",\n").replace("shutter ", "shutter\n").replace(" (", "\n(")
                           for lab in labels], fontsize=6, rotation=35, ha="right")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="the TUM rgbd_dataset_freiburg1_xyz folder")
    p.add_argument("--bags", nargs="+", required=True, help="relpose_record_tum bags of that sequence")
    p.add_argument("--focal-px", type=float, default=517.0)
    p.add_argument("--parts", default="1234", help="which parts to run (digits 1-4)")
    p.add_argument("--plot", help="PNG of parts 3 and 4")
    a = p.parse_args(argv)
    seq = tum.load_sequence(a.data)
    gt = np.loadtxt(Path(a.data) / "groundtruth.txt", comments="#")
    steps = [_step(seq, read_matches_bag(b)) for b in a.bags]
    offsets, simulated = {}, {}
    if "1" in a.parts:
        part_variants(a.bags, a.focal_px)
    if "2" in a.parts:
        part_undistortion(a.bags, a.focal_px)
    if "3" in a.parts:
        offsets = part_offsets(seq, gt, a.bags, a.focal_px)
    if "4" in a.parts:
        simulated = part_simulation(seq, gt, steps, a.focal_px)
    if a.plot:
        plot(a.plot, offsets, simulated, steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
