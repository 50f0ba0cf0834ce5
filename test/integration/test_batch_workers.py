"""Local-engine pool workers start prepared: one BLAS thread per library (threadpoolctl) and the
solver's kernels loaded by the forkserver (relpose_ros.batch.preload) before it forked them."""
import os
from concurrent.futures import ProcessPoolExecutor

from relpose_ros.batch.engines import _init_worker, _pool_context


def _worker_state():
    from threadpoolctl import threadpool_info

    from relpose_ros import process_setup

    return os.getpid(), [d["num_threads"] for d in threadpool_info()], process_setup._prepared


def test_pool_workers_have_one_blas_thread_and_are_prepared_before_any_task():
    with ProcessPoolExecutor(2, mp_context=_pool_context(), initializer=_init_worker,
                             initargs=(os.getpid(),)) as pool:
        states = [f.result(timeout=300) for f in [pool.submit(_worker_state) for _ in range(4)]]
    for pid, threads, prepared in states:
        assert pid != os.getpid()
        assert threads and all(n == 1 for n in threads), threads
        assert prepared
