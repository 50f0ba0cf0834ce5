"""Run solve_relative_pose in one child process (no ROS).

An rclpy executor shares the GIL with the solver; C stages that keep the GIL (executor gaps of up
to 0.1 s, once 0.4 s, measured with the SDP in a thread) would stall it. ProcessSolver has the
signature of solve_relative_pose; the calling thread only waits on a pipe, and a solver crash
cannot take the node down. The child is `python -c ...` running _serve(), speaking pickles over stdin/stdout (no
__main__ re-import as with multiprocessing "spawn"). It ignores SIGINT/SIGTERM (the parent owns
shutdown), exits on EOF, and is replaced on the next call if it died (a call during which it dies
raises SolverProcessError). Solver exceptions are re-raised in the parent with their type.
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading


# sys.path[0] (the cwd for -c) is replaced by the root this package was imported from, so the child
# runs the same copy of relpose_ros as the parent whatever the working directory.
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_CHILD = f"import sys; sys.path[0] = {_ROOT!r}; from relpose_ros.ros.solver_process import _serve; _serve()"


class SolverProcessError(RuntimeError):
    """The child process died or sent garbage."""


class ProcessSolver:
    def __init__(self):
        self._lock = threading.Lock()
        self._proc = self._spawn()

    @staticmethod
    def _spawn() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", _CHILD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE)

    def __call__(self, f1, f2, **kwargs):
        with self._lock:
            if self._proc.poll() is not None:
                self._proc = self._spawn()
            try:
                pickle.dump((f1, f2, kwargs), self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self._proc.stdin.flush()
                ok, value = pickle.load(self._proc.stdout)
            except (OSError, EOFError, pickle.UnpicklingError) as exc:
                self._proc.kill()
                raise SolverProcessError(f"solver process failed: {exc!r}") from exc
        if not ok:
            raise value
        return value

    def close(self, timeout: float = 5.0) -> None:
        """Close the child's stdin (it exits after the current solve) and reap it."""
        with self._lock:
            try:
                self._proc.stdin.close()
                self._proc.wait(timeout)
            except (OSError, subprocess.TimeoutExpired):
                self._proc.kill()
                self._proc.wait()


def _serve() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):  # a group-wide signal must not cut a solve short
        signal.signal(sig, signal.SIG_IGN)
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints of the solver go to stderr, not into the protocol
    from relpose_ros import single_threaded_blas
    from relpose_ros.core import solve_relative_pose

    single_threaded_blas()

    inp = sys.stdin.buffer
    while True:
        try:
            f1, f2, kwargs = pickle.load(inp)
        except EOFError:
            return
        try:
            reply = (True, solve_relative_pose(f1, f2, **kwargs))
        except Exception as exc:  # noqa: BLE001 - sent back and re-raised in the parent
            reply = (False, exc)
        try:
            data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - unpicklable exception
            data = pickle.dumps((False, RuntimeError(repr(exc))))
        out.write(data)
        out.flush()


if __name__ == "__main__":
    _serve()
