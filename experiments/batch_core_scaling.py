"""Does a second busy process slow the first on this machine, whatever it runs?

    .venv/bin/python experiments/batch_core_scaling.py --rounds 3

CPU time per unit of work in one process running alone, then in each of two processes running
at the same time, for three loads: relpose_batch's per-pair solve (solve_pair, node defaults,
N 100, 20% outliers), a pure-Python integer loop and a loop of small numpy eigen-decompositions.
Rounds alternate alone / two at once; medians are printed. If every load is slower two at a time,
the cause is shared hardware (two vCPUs on one physical core, shared caches or clock), not the
batch engine: that part of 1 -> 2 worker scaling no pool setting can recover.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import numpy as np


def _solver_work(n: int):
    from relpose_ros.batch.config import load_params
    from relpose_ros.batch.synthetic_db import bearing_tasks, instances
    from relpose_ros.batch.tasks import solve_pair
    from relpose_ros.process_setup import prepare_process

    prepare_process()
    params = load_params(None)
    tasks = bearing_tasks(instances(n, num_points=100, outlier_ratio=0.2))
    return lambda: [solve_pair(t, params) for t in tasks]


def _python_work(n: int):
    return lambda: [sum(i * i for i in range(20_000)) for _ in range(n)]


def _numpy_work(n: int):
    rng = np.random.default_rng(0)
    mats = [m @ m.T for m in rng.normal(size=(n, 9, 9))]
    return lambda: [[np.linalg.eigh(m) for m in mats] for _ in range(20)]


LOADS = {"solver": (_solver_work, 120), "python": (_python_work, 150), "numpy": (_numpy_work, 500)}


def _run(load: str, start, out):
    make, n = LOADS[load]
    work = make(n)
    work()  # warm
    start.wait()
    c0 = time.process_time()
    work()
    out.put((time.process_time() - c0) / n)


def measure(load: str, procs: int) -> float:
    """Mean CPU seconds per unit of work over `procs` processes started together."""
    ctx = mp.get_context("forkserver")
    start, out = ctx.Barrier(procs), ctx.Queue()
    ps = [ctx.Process(target=_run, args=(load, start, out)) for _ in range(procs)]
    for p in ps:
        p.start()
    res = [out.get() for _ in ps]
    for p in ps:
        p.join()
    return float(np.mean(res))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--loads", nargs="+", default=list(LOADS), choices=list(LOADS))
    a = p.parse_args(argv)
    for load in a.loads:
        one, two = [], []
        for r in range(a.rounds):
            one.append(measure(load, 1))
            two.append(measure(load, 2))
            print(f"{load} round {r + 1}: alone {1e3 * one[-1]:.3f} ms, two at once {1e3 * two[-1]:.3f} ms "
                  f"(x{two[-1] / one[-1]:.2f})", flush=True)
        m1, m2 = np.median(one), np.median(two)
        print(f"{load}: CPU per unit alone {1e3 * m1:.3f} ms, two at once {1e3 * m2:.3f} ms: x{m2 / m1:.2f} "
              f"(medians of {a.rounds}); per round x{', x'.join(f'{y / x:.2f}' for x, y in zip(one, two))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
