"""relpose_bench: the seed's §6 experiments (synthetic sweeps, real bags) against baselines and peers.

    relpose_bench --out DIR [--instances K] [--methods sdp,fast,8pt,...] [--sweeps sigma,N,fov,t]
                  [--quick] [--bags BAG [BAG ...]] [--no-synthetic]

Writes DIR/synthetic.csv (one row per instance and method), DIR/sweep_<param>.png (seed Fig. 2
style), DIR/timing_vs_N.png, DIR/summary.md and, with --bags, DIR/real.csv and DIR/real.png.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

from relpose_ros.bench import methods as M
from relpose_ros.bench import plots
from relpose_ros.bench import report
from relpose_ros.bench import sweeps

DEFAULT_INSTANCES = 50  # the seed used 200 per setting (pass --instances 200); sdp costs ~0.4 s each
QUICK_INSTANCES = 3


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="relpose_bench", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=f"methods known here: {', '.join(M.known_names())} "
                                       "(groups: all, ours, nonmin, cheap = all but sdp; "
                                       "ours also as NAME+ransac, NAME+gnc)")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--instances", type=int, default=None,
                   help=f"instances per setting (default {DEFAULT_INSTANCES}; --quick: {QUICK_INSTANCES})")
    p.add_argument("--methods", nargs="+", default=None,
                   help="method names, comma- or space-separated (default: all available)")
    p.add_argument("--sweeps", nargs="+", default=None,
                   help="subset of sweeps: sigma, N, fov, t (default: all four)")
    p.add_argument("--quick", action="store_true",
                   help=f"a few instances ({QUICK_INSTANCES}) on a reduced grid with small N (CI smoke run)")
    p.add_argument("--seed", type=int, default=0, help="base generator seed (instance k uses seed+k)")
    p.add_argument("--bags", nargs="+", default=None, metavar="BAG",
                   help="bags recorded by relpose_record_tum: same metrics on every frame")
    p.add_argument("--max-frames", type=int, default=None, help="at most this many frames per bag")
    p.add_argument("--no-synthetic", action="store_true", help="skip the synthetic sweeps (bags only)")
    p.add_argument("--opencv-threshold", type=float, default=1.5e-3,
                   help="OpenCV Sampson threshold on real data, normalized units (default 1.5e-3 ~ 0.8 px "
                        "at f=517); synthetic runs set it per setting so that all points are kept")
    p.add_argument("--from-csv", nargs="+", default=None, metavar="CSV",
                   help="no run: redraw figures and summary from synthetic.csv / real.csv of an earlier run")
    p.add_argument("--accuracy", nargs="*", default=None, metavar="GRID",
                   help="ground-truth accuracy grids (baseline, narrow_fov; none given: both): medians and "
                        "pose AUC, DIR/accuracy.csv and DIR/accuracy_<grid>.png")
    p.add_argument("--threshold-px", type=float, nargs="+", default=[1.0], metavar="PX",
                   help="inlier threshold in pixels given to every method (default 1); several values "
                        "(accuracy grids only): every method runs at each, and the summary adds each method "
                        "at its best threshold per grid")
    p.add_argument("--focal-px", type=float, default=None,
                   help="focal length of the bags' camera (pixels; default: the focal_px the bag stores "
                        "with each frame, if any): methods get threshold-px / focal-px")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--dpi", type=int, default=72, help="PNG resolution (default 72: small files)")
    return p


def _provenance() -> str:
    """Commit of the checkout the solver was imported from, and whether solver files were modified."""
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        head = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", "relpose_ros"],
                               capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return "solver version: unknown (no git)"
    dirty = [ln[3:] for ln in dirty if ln.strip() and "bench/" not in ln]
    from relpose_ros import core

    text = f"solver from commit {head or '?'}; core.METHODS = {core.METHODS}"
    return text + (f"; uncommitted changes in {', '.join(dirty)}" if dirty else "")


def _load() -> str:
    try:
        return "%.1f" % os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return "?"


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    argv_list = sys.argv[1:] if argv is None else list(argv)
    os.makedirs(args.out, exist_ok=True)
    notes: list[str] = []

    def note(msg):
        print(msg, file=sys.stderr)
        notes.append(msg)

    try:
        names = M.parse_names(args.methods)
        methods = M.build(names, opencv_threshold=args.opencv_threshold, note=note)
        sweep_names = sweeps.resolve_sweep_names(args.sweeps)
    except ValueError as exc:
        print(f"relpose_bench: {exc}", file=sys.stderr)
        return 2
    if not methods:
        print("relpose_bench: no method available", file=sys.stderr)
        return 2
    names = [m.name for m in methods]
    if not any(m.certifying for m in methods):
        note("note: no certifying method selected: f* and the gap columns are NaN")
    grid = sweeps.QUICK_SWEEPS if args.quick else sweeps.SWEEPS
    grid = {k: grid[k] for k in sweep_names}
    k = args.instances if args.instances is not None else (QUICK_INSTANCES if args.quick else DEFAULT_INSTANCES)
    progress = not args.no_progress
    t0 = time.perf_counter()
    load0 = _load()
    notes.append(_provenance())
    outputs = []

    if len(args.threshold_px) > 1 and args.accuracy is None and not args.from_csv:
        print("relpose_bench: several --threshold-px values need --accuracy", file=sys.stderr)
        return 2
    synth_rows, real_rows, acc_rows = [], [], []
    if args.from_csv:
        for path in args.from_csv:
            rows = report.read_csv(path)
            (acc_rows if rows and "grid" in rows[0] else real_rows if rows and "bag" in rows[0]
             else synth_rows).extend(rows)
        present = {r["method"] for r in synth_rows + real_rows + acc_rows}
        names = [n for n in names if n in present] + sorted(present - set(names))
        if synth_rows:
            grid = {p: v for p, v in grid.items() if any(sweeps.in_sweep(r, p) for r in synth_rows)}
        notes.append("redrawn from " + ", ".join(args.from_csv))
    elif args.accuracy is not None:
        try:
            cells = sweeps.accuracy_cells(args.accuracy)
        except ValueError as exc:
            print(f"relpose_bench: {exc}", file=sys.stderr)
            return 2
        acc_rows = sweeps.run_accuracy(methods, cells, k, args.seed, args.threshold_px, progress)
        outputs.append(report.write_csv(acc_rows, os.path.join(args.out, "accuracy.csv"), report.ACCURACY_FIELDS))
    elif not args.no_synthetic:
        n_set = len(sweeps.settings_for(grid))
        print(f"relpose_bench: {n_set} settings x {k} instances x {len(methods)} methods "
              f"({', '.join(names)}) -> {args.out}", file=sys.stderr)
        synth_rows = sweeps.run_synthetic(methods, grid, k, args.seed, progress)
        outputs.append(report.write_csv(synth_rows, os.path.join(args.out, "synthetic.csv"),
                                        report.SYNTH_FIELDS))
    if synth_rows:
        for param in grid:
            outputs.append(plots.sweep_figure(synth_rows, param, names,
                                              os.path.join(args.out, f"sweep_{param}.png"), dpi=args.dpi))
        if "num_points" in grid:
            outputs.append(plots.timing_figure(synth_rows, names, os.path.join(args.out, "timing_vs_N.png"),
                                               dpi=args.dpi))

    for grid in dict.fromkeys(r["grid"] for r in acc_rows):
        outputs += plots.accuracy_figures(acc_rows, grid, names, args.out, dpi=args.dpi)
    if args.bags and not args.from_csv:
        try:
            ctx = {"threshold_px": args.threshold_px[0], **({"focal_px": args.focal_px} if args.focal_px else {})}
            real_rows = sweeps.run_bags(methods, args.bags, progress, args.max_frames, ctx)
        except ImportError as exc:
            note(f"note: cannot read bags ({exc}); skipping --bags")
        except ValueError as exc:  # bag_io.BagError: missing / corrupt / unsuitable bag
            print(f"relpose_bench: {exc}", file=sys.stderr)
            return 2
        if real_rows:
            outputs.append(report.write_csv(real_rows, os.path.join(args.out, "real.csv"), report.REAL_FIELDS))
    if real_rows:
        outputs.append(plots.real_figure(real_rows, names, os.path.join(args.out, "real.png"), dpi=args.dpi))

    cmd = "relpose_bench " + " ".join(shlex.quote(a) for a in argv_list)
    notes.append(f"{len(synth_rows) // max(len(names), 1)} synthetic instances, "
                 f"{len(real_rows) // max(len(names), 1)} real frames, {time.perf_counter() - t0:.0f} s wall time; "
                 f"load average {load0} at start, {_load()} at end on {os.cpu_count()} cores "
                 "(timings scale with the load)")
    md = report.summary_markdown(synth_rows, names, grid if synth_rows else None, real_rows, cmd, notes,
                                 acc_rows)
    path = os.path.join(args.out, "summary.md")
    with open(path, "w") as fh:
        fh.write(md)
    outputs.append(path)
    print("relpose_bench: wrote " + ", ".join(outputs), file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
