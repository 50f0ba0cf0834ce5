"""relpose_bench frontend: camera front-end throughput at 640x480 (frames/s, SIFT and ORB side by side)
and, with --accuracy, rotation error against the exact ground truth of rendered images.

    flock /tmp/bench.lock .venv/bin/relpose_bench frontend [--frames 20] [--rounds 2] [--tum SEQ]
    .venv/bin/relpose_bench frontend --accuracy

Per frame: decode the sensor_msgs/Image fields (rgb8), gray, FrontEnd.push (detect 2000 features,
undistort, match against the previous frame). Detectors are interleaved frame by frame so that both
see the same machine load; figures are medians over frames of per-frame wall time. Input: the
rendered synthetic sequence (relpose_ros.data.render) and, with --tum, a TUM sequence's images.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from msg_adapters.image import pack_image, unpack_image

from relpose_ros.frontend.images import to_gray8
from relpose_ros.frontend.pipeline import FrontEnd, FrontendConfig, ImageFrame


def time_frontends(images, camera, detectors=("sift", "orb"), encoding: str = "rgb8", rounds: int = 1,
                   max_features: int = 2000) -> dict:
    """{detector: dict(fps, ms_median, ms_p90, matches_median, frames)} over rounds passes of images
    (a list of arrays as `encoding` holds them)."""
    packed = [pack_image(img, encoding) for img in images]
    ends = {d: FrontEnd(FrontendConfig(detector=d, max_features=max_features)) for d in detectors}
    times = {d: [] for d in detectors}
    matches = {d: [] for d in detectors}
    for r in range(rounds):
        for k, p in enumerate(packed):
            for d in detectors:
                stamp = (r * len(packed) + k + 1) * 10**8
                t0 = time.perf_counter()
                gray = to_gray8(unpack_image(p["height"], p["width"], encoding, p["step"], p["data"]), encoding)
                step = ends[d].push(ImageFrame(stamp, gray, camera))
                dt = time.perf_counter() - t0
                if step.matches is not None:
                    times[d].append(dt)
                    matches[d].append(len(step.matches))
    out = {}
    for d in detectors:
        t = np.array(times[d])
        out[d] = {"fps": 1.0 / float(np.median(t)), "ms_median": 1e3 * float(np.median(t)),
                  "ms_p90": 1e3 * float(np.percentile(t, 90)), "matches_median": float(np.median(matches[d])),
                  "frames": len(t)}
    return out


def format_table(results: dict, title: str) -> str:
    lines = [f"{title}", "| detector | frames/s (median) | ms per frame (median / p90) | matches (median) | frames |",
             "|---|---|---|---|---|"]
    for d, r in results.items():
        lines.append(f"| {d} | {r['fps']:.1f} | {r['ms_median']:.0f} / {r['ms_p90']:.0f} | "
                     f"{r['matches_median']:.0f} | {r['frames']} |")
    return "\n".join(lines)


def rendered_accuracy(detector: str, model: str, num_frames: int = 21, robust: str = "ransac") -> dict:
    """Median / max rotation error (deg) and certified fraction of solve_relative_pose on consecutive
    rendered frames (relpose_ros.data.render, camera model `model`) against the exact ground truth."""
    from relpose_ros.core import solve_relative_pose
    from relpose_ros.data import render
    from relpose_ros.geometry.so3 import rotation_angle_deg

    cam = render.default_camera(model)
    frames = render.render_sequence(num_frames, cam)
    fe = FrontEnd(FrontendConfig(detector=detector, weights="scale"))
    errs, certified, n = [], 0, []
    for prev, f in zip([None] + frames[:-1], frames):
        m = fe.push(ImageFrame(f.stamp_ns, f.image, cam)).matches
        if m is None:
            continue
        T = np.linalg.inv(prev.T_wc) @ f.T_wc
        res = solve_relative_pose(m.f1, m.f2, weights=m.weights, robust=robust)
        errs.append(rotation_angle_deg(res.R, T[:3, :3]) if res.R is not None else np.inf)
        certified += bool(res.certified)
        n.append(len(m))
    return {"median_deg": float(np.median(errs)), "max_deg": float(np.max(errs)),
            "certified": certified, "pairs": len(errs), "matches_median": float(np.median(n))}


def main(argv=None) -> int:
    import cv2

    from relpose_ros.data import render, tum

    p = argparse.ArgumentParser(prog="relpose_bench frontend", description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--rounds", type=int, default=2, help="passes over the frames (each pass's first frame excluded)")
    p.add_argument("--tum", type=Path, default=None, help="also time a TUM sequence folder's images")
    p.add_argument("--accuracy", action="store_true",
                   help="rotation error vs exact ground truth on the rendered sequence, per detector and camera model")
    a = p.parse_args(argv)
    print(f"cv2 {cv2.__version__}, cv2 threads {cv2.getNumThreads()}, cpus {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.1f}")
    cam = render.default_camera()
    images = [render.encode_gray(f.image, "rgb8") for f in render.render_sequence(a.frames, cam)]
    print(format_table(time_frontends(images, cam, rounds=a.rounds), "synthetic 640x480 (rgb8, plumb_bob)"))
    if a.tum is not None:
        seq = tum.load_sequence(a.tum)
        imgs = [cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in seq.images[:a.frames]]
        print(format_table(time_frontends(imgs, tum.camera_for(a.tum).model(), rounds=a.rounds),
                           f"TUM {seq.folder.name} 640x480 (rgb8)"))
    if a.accuracy:
        print("rendered sequence, 20 consecutive pairs, solve_relative_pose(robust='ransac', weights=scale)")
        print("| detector | camera model | median / max rotation error (deg) | certified | matches (median) |")
        print("|---|---|---|---|---|")
        for det in ("sift", "orb"):
            for model in ("plumb_bob", "rational_polynomial", "equidistant"):
                r = rendered_accuracy(det, model)
                print(f"| {det} | {model} | {r['median_deg']:.4f} / {r['max_deg']:.4f} | "
                      f"{r['certified']}/{r['pairs']} | {r['matches_median']:.0f} |")
    return 0
