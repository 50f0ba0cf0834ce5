"""Can a cost test tell the twisted pair apart? The measurements behind docs/robust.md, "Planar scenes".

    .venv/bin/python experiments/twisted_pair_tests.py --seeds 40 --bags BAG [BAG ...]

For every result labelled `ambiguous` by solve_relative_pose(robust="ransac") (planar synthetic
scenes N 100, sigma 0.5 px, and the pairs of the given bags): the published pose and the alternative
are each refined by least-squares angular Sampson LM on the consensus, then a Vuong-style paired test
of the two non-nested fits: z = sum_i d_i / (sqrt(n) sd(d)), d_i = e_opt,i^2 - e_alt,i^2 (z ~ N(0, 1)
when both fit equally well; z < -2.58 would favour the optimum at 1%). Printed per pair: z, the cost
difference in units of the robust residual variance, each pose's rotation error against the truth,
and whether the two refinements merged (< 1 deg apart); per set the status counts and the published
poses' rotation error median.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from relpose_ros.core import solve_relative_pose
from relpose_ros.data.bags import read_matches_bag
from relpose_ros.data.synthetic import make_instance
from relpose_ros.geometry.so3 import rotation_angle_deg
from relpose_ros.local import sampson

Z_1PCT = 2.576


def paired_test(f1, f2, opt, alt):
    """(z, cost difference / sigma^2, refined opt, refined alt) of least-squares Sampson fits."""
    Ra, ta, fa, ea, _ = sampson.refine(f1, f2, *opt, 1.0, kind="squared")
    Rb, tb, fb, eb, _ = sampson.refine(f1, f2, *alt, 1.0, kind="squared")
    d = ea**2 - eb**2
    z = d.sum() / (np.sqrt(len(d)) * d.std(ddof=1))
    sigma2 = np.median(ea**2) / 0.4549  # median of chi2_1
    return z, (fb - fa) / sigma2, (Ra, ta), (Rb, tb)


def run(cases, label: str, **kw) -> collections.Counter:
    """cases: (f1, f2, R_true); prints one line per ambiguous result, returns the tallies."""
    tally, errors = collections.Counter(), []
    for k, (f1, f2, R, kwargs) in enumerate(cases):
        res = solve_relative_pose(f1, f2, robust="ransac", **kwargs)
        tally[res.status] += 1
        if res.R is not None:
            errors.append(rotation_angle_deg(res.R, R))
        if res.status != "ambiguous" or not res.alternatives:
            continue
        m = res.inliers
        z, dcost, a, b = paired_test(f1[m], f2[m], (res.R, res.t), res.alternatives[0])
        ea, eb = rotation_angle_deg(a[0], R), rotation_angle_deg(b[0], R)
        merged = rotation_angle_deg(a[0], b[0]) < 1.0
        tally["truth nearer the alternative"] += int(eb < ea)
        tally["z decides (|z| > 2.58)"] += int(abs(z) > Z_1PCT)
        wrong_way = (z < -Z_1PCT and ea > eb) or (z > Z_1PCT and eb > ea)
        tally["z decides for the pose farther from the truth"] += int(wrong_way)
        print(f"{label} #{k:2d}: n {m.sum():4d}  z {z:+6.2f}  cost(alt) - cost(opt) {dcost:+8.1f} sigma^2  "
              f"rotation error opt {ea:.2f} alt {eb:.2f} deg{'  (merged)' if merged else ''}")
    print(f"{label}: {dict(tally)}; published rotation error median {np.median(errors):.3f} deg")
    return tally


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=40)
    p.add_argument("--bags", nargs="*", default=[])
    a = p.parse_args(argv)
    planar = [make_instance(s, 100, 0.5, planar=True) for s in range(a.seeds)]
    run([(i.f1, i.f2, i.R, {}) for i in planar], "planar")
    for bag in a.bags:
        frames = [f for f in read_matches_bag(bag) if f.R is not None]
        run([(f.f1, f.f2, f.R, {"focal_px": f.focal_px}) for f in frames], bag)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
