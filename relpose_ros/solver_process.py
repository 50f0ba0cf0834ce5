"""Run solve_relative_pose in one child process (no ROS).

Clarabel holds the GIL for the whole SDP solve (~0.4 s), which would stall an rclpy executor running
in the same process. ProcessSolver has the signature of solve_relative_pose; the calling thread only
waits on a pipe. A crashed child is replaced on the next call (that call raises).
"""
from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from .core import solve_relative_pose


def _child_init() -> None:
    """The parent owns SIGINT/SIGTERM handling (a Ctrl-C reaches the whole process group)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _warmup() -> bool:
    return True


class ProcessSolver:
    def __init__(self, func=solve_relative_pose):
        self._func = func
        self._pool = self._new_pool()

    @staticmethod
    def _new_pool() -> ProcessPoolExecutor:
        pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_child_init)
        pool.submit(_warmup)  # start the child and import the solver now, not at the first message
        return pool

    def __call__(self, f1, f2, **kwargs):
        try:
            return self._pool.submit(self._func, f1, f2, **kwargs).result()
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
            raise

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
