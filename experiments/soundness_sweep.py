"""Every certified optimum against the data and the SDP, across regimes, tolerances and modes.

    .venv/bin/python experiments/soundness_sweep.py --seeds 6

Regimes (make_instance, seeds 1000..): generic N 30, N 8, pure rotation, T 5 mm, FOV 10 deg,
planar, sigma 5 px, 30% outliers; every third seed with random weights (0.2-3) without robust.
Per instance: the default, loose (abs 1e-7, rel 1e-4) and tight (abs 1e-12, rel 1e-9)
tolerances x robust None / "ransac" x method "auto" / "fast". For each result whose optimum is
certified (res.optimum_certified): the bound recomputed by verify_certificate equals
res.lower_bound; the algebraic cost of (R_certified, t_certified) on the certified pairs, computed
here from the bearings, is within the certificate's own tolerance of that bound; and the seed's
SDP on the same pairs finds neither a lower cost nor a bound above it. Prints every violation and
the totals (a sound solver prints "bad 0").
"""
from __future__ import annotations

import argparse
import itertools
import warnings

import numpy as np

from relpose_ros.core import solve_relative_pose, verify_certificate
from relpose_ros.data.synthetic import make_instance

REGIMES = {
    "generic": dict(num_points=30),
    "N8": dict(num_points=8),
    "pure rotation": dict(num_points=40, translation=0.0),
    "T 5 mm": dict(num_points=50, translation=0.005),
    "FOV 10": dict(num_points=60, fov_deg=10),
    "planar": dict(num_points=50, planar=True),
    "sigma 5 px": dict(num_points=30, sigma_px=5.0),
    "30% outliers": dict(num_points=80, outlier_ratio=0.3),
}
TOLERANCES = [dict(), dict(abs_tol=1e-7, rel_tol=1e-4), dict(abs_tol=1e-12, rel_tol=1e-9)]


def algebraic_cost(f1, f2, R, t, w) -> float:
    """sum w (t . (f1 x R f2))^2 (seed eq. 3), straight from the bearings."""
    r = np.cross(f1, f2 @ R.T) @ t
    return float(np.sum((1.0 if w is None else w) * r * r))


def problems(inst, w, tol, res) -> list[str]:
    """Violations of one certified result (empty when sound)."""
    mask = res.inliers_certified if res.inliers_certified is not None else res.inliers
    mask = np.ones(len(inst.f1), bool) if mask is None else mask
    f1, f2, ww = inst.f1[mask], inst.f2[mask], None if w is None else w[mask]
    cost = algebraic_cost(f1, f2, res.R_certified, res.t_certified, ww)
    allow = max(tol.get("abs_tol", 1e-9) * (1.0 if ww is None else ww[ww > 0].min()), tol.get("rel_tol", 1e-6) * cost)
    out = []
    lb = verify_certificate(inst.f1, inst.f2, res)
    if abs(lb - res.lower_bound) > 1e-9 * max(1.0, abs(cost)):
        out.append(f"recomputed bound {lb:.6e} != {res.lower_bound:.6e}")
    if cost - lb > 1.0001 * allow + 1e-15:
        out.append(f"gap {cost - lb:.3e} > allowed {allow:.3e}")
    sdp = solve_relative_pose(f1, f2, method="sdp", weights=ww, refine=None)
    if sdp.R is not None and sdp.cost < cost - 1.01 * max(allow, 1e-12):
        out.append(f"SDP cost {sdp.cost:.6e} below the certified {cost:.6e}")
    if sdp.lower_bound is not None and sdp.lower_bound > cost + max(allow, 1e-12):
        out.append(f"SDP bound {sdp.lower_bound:.6e} above the certified cost {cost:.6e}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=6, help="instances per regime")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    total = certified = bad = 0
    for name, kw in REGIMES.items():
        for s in range(args.seeds):
            inst = make_instance(1000 + s, **kw)
            w = np.random.default_rng(s).uniform(0.2, 3.0, len(inst.f1)) if s % 3 == 0 else None
            for tol, robust, method in itertools.product(TOLERANCES, (None, "ransac"), ("auto", "fast")):
                if robust and w is not None:
                    continue
                total += 1
                res = solve_relative_pose(inst.f1, inst.f2, method=method, weights=w, robust=robust, **tol)
                if not res.optimum_certified:
                    continue
                certified += 1
                found = problems(inst, w, tol, res)
                if found:
                    bad += 1
                    print("BAD", name, s, tol, robust, method, res.status, found, flush=True)
        print(f"{name}: solves {total}, certified optima {certified}, bad {bad} (cumulative)", flush=True)
    print(f"TOTAL solves {total}, certified optima {certified}, bad {bad}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
