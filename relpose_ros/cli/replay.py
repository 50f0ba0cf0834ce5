"""relpose_replay BAG: replay recorded /matches through the relpose node and score it against
ground truth (per-pair table, summary, JSON report, PNG plot).

Exit codes: 0 every input was answered (pose or diagnostic) or accounted as dropped;
1 some input got neither; 2 bad input (bag, options); 3 internal error.
"""
from __future__ import annotations

import argparse
import os
import sys

from relpose_ros.evaluation import replay_scoring as ev
from relpose_ros.data.bags import MATCHES_TOPIC, frames_from_raw, read_raw
from relpose_ros.progress import progress
from relpose_ros.cli.common import CliError, finite_float, int_at_least, refuse_existing, run


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="relpose_replay", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", help="matches bag folder (relpose_record_tum / relpose_synth_bag)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--fast", action="store_true",
                   help="publish each input as soon as the previous one is answered (default)")
    g.add_argument("--rate", type=finite_float(0.0, strict=True), default=None,
                   help="publish at the recorded stamps, RATE x real time (drops are expected)")
    p.add_argument("--report", help="write the JSON report here (must not exist unless --force)")
    p.add_argument("--plot", help="write a PNG plot of errors and gaps per pair here (idem)")
    p.add_argument("--force", action="store_true", help="overwrite existing --report / --plot files")
    p.add_argument("--external", action="store_true", help="use a running node instead of starting one")
    p.add_argument("--node-name", default="relpose")
    p.add_argument("--method", default=None, help="node parameter method (sdp, auto, 8pt, 8pt+eig)")
    p.add_argument("--robust", default=None, help="node parameter robust (none, ransac, gnc)")
    p.add_argument("--queue-size", type=int_at_least(1), default=None,
                   help="node queue_size (in-process only; default: all inputs with --fast)")
    p.add_argument("--timeout", type=finite_float(0.0, strict=True), default=120.0,
                   help="seconds to wait for answers (> 0)")
    p.add_argument("--quiet", action="store_true", help="no table, no progress bar")
    return p


def _main(argv) -> int:
    a = parser().parse_args(argv)
    refuse_existing((a.report, a.plot), a.force)
    raw = read_raw(a.bag, on_warning=lambda w: print(f"relpose_replay: warning: {w}", file=sys.stderr))
    frames = frames_from_raw(raw, a.bag)  # validates the bag (BagError is a ValueError)
    if not frames:
        raise CliError(f"{a.bag}: no {MATCHES_TOPIC} messages")
    if all(f.R is None for f in frames):
        print(f"relpose_replay: warning: {a.bag} has no ground truth; errors are not computed",
              file=sys.stderr)
    msgs = [(f.stamp_ns, data) for f, (_, data) in zip(frames, raw[MATCHES_TOPIC])]
    if len({s for s, _ in msgs}) < len(msgs):
        raise CliError(f"{a.bag}: /matches stamps are not unique; answers are paired by stamp")
    data = _replay(a, msgs)
    rows = ev.evaluate(frames, data.poses, data.diags, data.dropped)
    summary = ev.summarize(rows, data.dropped)
    if not a.quiet:
        print(ev.format_table(rows))
    print(ev.format_summary(summary))
    meta = {"bag": os.path.abspath(a.bag), "method": a.method, "robust": a.robust,
            "mode": "external" if a.external else "in-process",
            "playback": "fast" if a.rate is None else f"rate {a.rate}"}
    if a.report:
        ev.write_report(a.report, rows, summary, meta)
    if a.plot:
        ev.write_plot(a.plot, rows, os.path.basename(os.path.normpath(a.bag)))
    if summary["missing"]:
        print(f"relpose_replay: {summary['missing']} input(s) got neither a pose nor an accounted "
              "drop or diagnostic", file=sys.stderr)
        return 1
    return 0


def _replay(a, msgs):
    from relpose_ros.ros.replay import ReplayError, node_parameters, run_replay

    fast = a.rate is None
    qsize = a.queue_size if a.queue_size is not None else (min(1000, len(msgs)) if fast else None)
    # in-process: the watchdog gets the whole --timeout (scoring must not lose slow solves), and
    # --fast answers every input in turn, so no staleness limit (a slow solve is not a stale input)
    local = not a.external
    params = node_parameters(a.method, a.robust, qsize if local else None,
                             0.0 if fast and local else None, a.timeout if local else None)
    bar = None if a.quiet else (lambda xs: progress(xs, len(xs), "replay"))
    try:
        return run_replay(msgs, external=a.external, node_name=a.node_name, params=params, fast=fast,
                          rate=a.rate or 1.0, timeout=a.timeout, progress=bar)
    except ReplayError as exc:
        raise CliError(str(exc)) from None


def main(argv=None) -> int:
    return run("relpose_replay", _main, argv)


if __name__ == "__main__":
    sys.exit(main())
