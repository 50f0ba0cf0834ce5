"""Engines that run chunks of pair tasks: a local process pool (default) or Ray tasks.

Both take an iterator of (chunk index, [PairTask]) and yield (chunk index, rows) as chunks finish,
in completion order, with a bounded number of chunks in flight (memory stays bounded on any input).
Both run the same function, tasks.solve_chunk, so their rows agree up to order and timings.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from relpose_ros.batch.tasks import solve_chunk

ENGINES = ("local", "ray")
IN_FLIGHT_PER_WORKER = 2
# Ray workers are new processes: the variables take effect before numpy loads BLAS (pool workers are
# forked after it loaded, so they get relpose_ros.process_setup's runtime limit instead).
SINGLE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _init_worker(parent: int) -> None:
    """Pool workers: Ctrl-C is the parent's to handle; exit when the parent is gone (kill -9)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _exit_with_parent(parent: int, every_s: float = 0.5) -> None:
    while _alive(parent):
        time.sleep(every_s)
    os._exit(0)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - exists, owned by someone else
        return True
    return True


def _pool_context():
    """forkserver: workers do not inherit the driver's open files (the store's lock) or threads;
    the solver modules are imported, BLAS limited to one thread and the compiled kernels loaded
    once in the server (relpose_ros.batch.preload), not per worker."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["relpose_ros.batch.tasks", "relpose_ros.batch.preload"])
    return ctx


class LocalEngine:
    """concurrent.futures.ProcessPoolExecutor with one worker per core by default."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or default_workers())
        if self.workers < 1:
            raise ValueError("--workers must be >= 1")

    def num_workers(self) -> int:
        return self.workers

    def run(self, chunks, params):
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=_pool_context(),
                                 initializer=_init_worker, initargs=(os.getpid(),)) as pool:
            pending = set()
            it = iter(chunks)
            try:
                while True:
                    for k, tasks in _take(it, self.workers * IN_FLIGHT_PER_WORKER - len(pending)):
                        pending.add(pool.submit(solve_chunk, k, tasks, params))
                    if not pending:
                        return
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        yield fut.result()
            finally:
                for fut in pending:
                    fut.cancel()


class RayEngine:
    """The same chunks as Ray tasks (one CPU each) on an existing cluster (address "auto" or
    HOST:PORT) or, without an address, on a local cluster of `workers` CPUs; chunk data and the
    parameters go by object reference, results are streamed back with ray.wait."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None):
        self.address = address
        self.workers = workers
        self._started = False
        self._cpus = None

    def _connect(self):
        import ray

        if not ray.is_initialized():
            kw = {"runtime_env": {"env_vars": SINGLE_THREAD_ENV}, "include_dashboard": False,
                  "log_to_driver": False}
            if self.address:
                ray.init(address=self.address, **kw)
            else:
                ray.init(num_cpus=self.workers or default_workers(), **kw)
            self._started = True
        return ray

    def num_workers(self) -> int:
        """Chunks run at once: `workers`, else the cluster's CPUs (as seen by the last run)."""
        if self.workers:
            return int(self.workers)
        if self._cpus is None:
            self._cpus = max(1, int(self._connect().cluster_resources().get("CPU", 1)))
        return self._cpus

    def run(self, chunks, params):
        ray = self._connect()
        try:
            remote = ray.remote(num_cpus=1)(solve_chunk)
            params_ref = ray.put(params)
            limit = self.num_workers() * IN_FLIGHT_PER_WORKER
            pending: list = []
            it = iter(chunks)
            while True:
                for k, tasks in _take(it, limit - len(pending)):
                    pending.append(remote.remote(k, ray.put(tasks), params_ref))
                if not pending:
                    return
                ready, pending = ray.wait(pending, num_returns=1)
                yield ray.get(ready[0])
        finally:
            self.close()

    def close(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False


def make_engine(name: str, workers: int | None = None, address: str | None = None):
    if name == "local":
        if address:
            raise ValueError("--address is only for --engine ray")
        return LocalEngine(workers)
    if name == "ray":
        return RayEngine(address, workers)
    raise ValueError(f"unknown engine {name!r}; expected one of {', '.join(ENGINES)}")


def _take(it, n):
    out = []
    for _ in range(max(0, n)):
        try:
            out.append(next(it))
        except StopIteration:
            break
    return out
