"""Per-setting table of docs/bench.md from relpose_bench CSVs (a run with sdp and a larger one without).

    relpose_bench table SDP_RUN/synthetic.csv NOSDP_RUN/synthetic.csv
"""
import argparse
import csv
from collections import defaultdict

import numpy as np

from relpose_ros.bench.sweeps import DEFAULTS

COLUMNS = (*DEFAULTS, "method", "certified", "gap", "rot_err_gt_deg")


def load(path):
    rows = defaultdict(list)
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: not a relpose_bench synthetic.csv (missing columns {', '.join(missing)})")
        for r in reader:
            vals = {k: float(r[k]) for k in DEFAULTS}
            for sweep in DEFAULTS:  # a row belongs to a sweep when all other parameters are default
                if all(vals[k] == DEFAULTS[k] for k in DEFAULTS if k != sweep):
                    rows[(sweep, vals[sweep], r["method"])].append(r)
    return rows


def pct(rs, pred):
    return f"{100 * np.mean([pred(r) for r in rs]):.0f}" if rs else "–"


def p95(rs, key="rot_err_gt_deg"):
    v = [float(r[key]) for r in rs if r[key] not in ("", "nan")]
    return f"{np.percentile(v, 95):.2g}" if v else "–"


def at_fstar(r):
    return r["gap"] not in ("", "nan") and abs(float(r["gap"])) <= 1e-9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="relpose_bench table", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sdp_csv", help="synthetic.csv of a run with sdp and fast")
    ap.add_argument("nosdp_csv", help="synthetic.csv of a larger run with auto and the baselines")
    args = ap.parse_args(argv)
    a, b = load(args.sdp_csv), load(args.nosdp_csv)
    settings = sorted({k[:2] for k in b}, key=lambda k: (list(DEFAULTS).index(k[0]), k[1]))
    print("| sweep | value | sdp / fast cert % (30) | auto cert % (200) | at f* %: 8pt+eig / opencv / C2P / "
          "GSalguero (200) | rot vs GT p95 [deg]: auto / 8pt+eig / opencv / GSalguero (200) |")
    print("|---|---|---|---|---|---|")
    cert = lambda r: r["certified"] == "True"  # noqa: E731
    for s in settings:
        g = lambda m, src=b, s=s: src.get((*s, m), [])  # noqa: E731
        print(f"| {s[0]} | {s[1]:g} | {pct(g('sdp', a), cert)} / {pct(g('fast', a), cert)} | "
              f"{pct(g('auto'), cert)} | {pct(g('8pt+eig'), at_fstar)} / {pct(g('opencv'), at_fstar)} / "
              f"{pct(g('C2P'), at_fstar)} / {pct(g('EssentialGSalguero'), at_fstar)} | {p95(g('auto'))} / "
              f"{p95(g('8pt+eig'))} / {p95(g('opencv'))} / {p95(g('EssentialGSalguero'))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
