"""Diagnostics of the fast certificate quoted in docs/bench_fast.md and docs/robust.md.

    .venv/bin/python experiments/fast_certificate.py [--instances 100] [--tightness-seeds 49 182]

Prints (1) how many phase-I Newton steps certify_local needs after the warm start, per setting
(N = 100, the seed default N = 10, and 2 px / N = 8 / FOV 60); (2) for the given hard-setting seeds,
the value of the 16-variable relaxation's own SDP (cvxpy + Clarabel) against the certified optimum of
the seed's relaxation: a relative gap > 0 means the fast certificate cannot exist there; (3) the median
time of degeneracy.classify at N = 200 and 1000 (C_E already built).
"""
import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from relpose_ros.certificate.essential16 import form as ef
from relpose_ros.certificate.essential16.dual import certify_local
from relpose_ros.certificate.essential16.pipeline import STRICT_MARGIN
from relpose_ros.core import solve_relative_pose
from relpose_ros.data.synthetic import make_instance
from relpose_ros.degeneracy.classify import classify
from relpose_ros.linalg import trace_scale
from relpose_ros.local.linear import linear_start
from relpose_ros.local.lm import refine_lm_essential
from relpose_ros.problem import essential_cost, validate_bearings

HARD = dict(num_points=8, sigma_px=2.0, fov_deg=60.0)
SETTINGS = {"N=100": dict(num_points=100), "seed default N=10": {}, "hard 2 px N=8 FOV 60": HARD}


def _scaled_CE(inst):
    CE = validate_bearings(inst.f1, inst.f2).essential_data
    return CE * trace_scale(CE)


def newton_steps(k: int) -> None:
    print("## phase-I Newton steps after the warm start (linear start + LM), certified instances")
    for name, cfg in SETTINGS.items():
        steps = []
        for s in range(k):
            CE = _scaled_CE(make_instance(seed=s, **cfg))
            R, t, _ = refine_lm_essential(CE, *linear_start(CE))
            c = certify_local(CE, R, t, target=-STRICT_MARGIN)
            f = essential_cost(CE, R, t)
            if f - c.lower_bound <= 1e-6 * f:
                steps.append(c.newton_iterations)
        steps = np.array(steps)
        print(f"- {name}: {len(steps)}/{k} certified; 0 steps {np.mean(steps == 0):.0%}, "
              f"<= 3 steps {np.mean(steps <= 3):.0%}, max {steps.max()}")


def tightness(seeds) -> None:
    import cvxpy as cp

    print("## 16-variable relaxation's SDP value vs the seed relaxation's certified optimum (hard setting)")
    A = ef.constraints()
    for s in seeds:
        inst = make_instance(seed=s, **HARD)
        ref = solve_relative_pose(inst.f1, inst.f2, method="sdp")
        CE = _scaled_CE(inst)
        f = essential_cost(CE, ref.R, ref.t)
        Z = cp.Variable((ef.N_E, ef.N_E), PSD=True)
        cons = [Z[0, 0] == 1] + [cp.trace(A[k] @ Z) == 0 for k in range(A.shape[0])]
        prob = cp.Problem(cp.Minimize(cp.trace(ef.objective(CE) @ Z)), cons)
        prob.solve(solver="CLARABEL")
        print(f"- seed {s}: sdp status {ref.status}; 16-var SDP value {prob.value:.6e}, optimum {f:.6e}, "
              f"relative gap {(f - prob.value) / f:.3%}")


def classify_timing() -> None:
    print("## degeneracy.classify median time (C_E built)")
    for n in (200, 1000):
        ts = []
        for s in range(20):
            inst = make_instance(seed=s, num_points=n)
            p = validate_bearings(inst.f1, inst.f2)
            res = solve_relative_pose(inst.f1, inst.f2, method="fast")
            _ = p.essential_data
            t0 = time.perf_counter()
            classify(p, res.R, res.t)
            ts.append(time.perf_counter() - t0)
        print(f"- N={n}: {1e3 * np.median(ts):.2f} ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--tightness-seeds", type=int, nargs="*", default=[49, 182])
    args = ap.parse_args(argv)
    with threadpool_limits(1):  # matrices here are at most 40x40: threads only add overhead
        newton_steps(args.instances)
        tightness(args.tightness_seeds)
        classify_timing()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
