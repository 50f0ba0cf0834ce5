"""Translation starts with M(R) = sum w m m^T summed from the bearings (local/refinement.py) against
M(R) = L^T C_E L from the 9x9 data matrix (compiled/degeneracy.m_matrix, what
degeneracy/pure_rotation.m_matrix gives): relative difference of M, of the start eigenvectors, and
of the published pose and status of solve_relative_pose with each (both call sites swapped).

    .venv/bin/python experiments/translation_starts_from_ce.py --seeds 40
"""
from __future__ import annotations

import argparse

import numpy as np

from relpose_ros.compiled import degeneracy as compiled_degeneracy
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import FOCAL_PX, make_instance
from relpose_ros.degeneracy import pure_rotation
from relpose_ros.geometry.residuals import cross_rows
from relpose_ros.local import refinement
from relpose_ros.problem import essential_data_matrix

FROM_BEARINGS = refinement.translation_starts


def _m_from_bearings(f1, f2, R, w):
    m = cross_rows(f1, f2 @ R.T)
    return (m * w[:, None]).T @ m


def _m_from_ce(f1, f2, R, w):
    return compiled_degeneracy.m_matrix(essential_data_matrix(f1, f2, w), np.ascontiguousarray(R, dtype=float))


def from_ce(f1, f2, R, weights=None, max_ratio=np.inf):
    """translation_starts with M(R) from C_E."""
    w = np.ones(len(f1)) if weights is None else np.asarray(weights, float)
    lam, V = np.linalg.eigh(_m_from_ce(f1, f2, R, w))
    k = 1 if lam[1] >= max_ratio * max(lam[0], 1e-300) else 3
    return [(R, V[:, j].copy()) for j in range(k)]


def _use(fn) -> None:
    refinement.translation_starts = fn
    pure_rotation.translation_starts = fn


def cases(seeds: int):
    for s in range(seeds):
        yield "default N100", make_instance(s, 100), None
        yield "30% outliers N200 ransac", make_instance(s, 200, outlier_ratio=0.3), "ransac"
        yield "pure rotation N100", make_instance(s, 100, translation=0.0), None
        yield "T 5 mm N50 ransac", make_instance(s, 50, translation=0.005), "ransac"
        yield "N12 2 px", make_instance(s, 12, sigma_px=2.0), None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=40)
    a = ap.parse_args()
    m_rel, v_abs = [], []

    def spy(f1, f2, R, weights=None, max_ratio=np.inf):
        w = np.ones(len(f1)) if weights is None else np.asarray(weights, float)
        Ma, Mb = _m_from_bearings(f1, f2, R, w), _m_from_ce(f1, f2, R, w)
        m_rel.append(np.abs(Ma - Mb).max() / np.abs(Ma).max())
        ours, other = FROM_BEARINGS(f1, f2, R, weights, max_ratio), from_ce(f1, f2, R, weights, max_ratio)
        v_abs.append(np.inf if len(ours) != len(other) else
                     max(min(np.abs(x - y).max(), np.abs(x + y).max()) for (_, x), (_, y) in zip(ours, other)))
        return ours

    worst, changed, count = {}, {}, {}
    for name, inst, robust in cases(a.seeds):
        out = []
        for fn in (FROM_BEARINGS, from_ce):
            _use(fn)
            out.append(solve_relative_pose(inst.f1, inst.f2, robust=robust, focal_px=FOCAL_PX))
        _use(spy)
        solve_relative_pose(inst.f1, inst.f2, robust=robust, focal_px=FOCAL_PX)
        p, q = out
        d = 0.0 if p.R is None or q.R is None else max(np.abs(p.R - q.R).max(), np.abs(p.t - q.t).max())
        worst[name] = max(worst.get(name, 0.0), d)
        count[name] = count.get(name, 0) + 1
        changed[name] = changed.get(name, 0) + (p.status != q.status or p.certified != q.certified
                                                 or (p.R is None) != (q.R is None))
    _use(FROM_BEARINGS)
    for name in worst:
        print(f"{name:26s} {count[name]:4d} instances: published (R, t) max |diff| {worst[name]:.1e}, "
              f"status/certified changed {changed[name]}")
    print(f"M(R) relative difference: median {np.median(m_rel):.1e}, max {np.max(m_rel):.1e} ({len(m_rel)} calls)")
    print(f"start eigenvectors max |diff|: median {np.median(v_abs):.1e}, max {np.max(v_abs):.1e}")


if __name__ == "__main__":
    main()
