"""Run solve_relative_pose in a child process, with a per-solve deadline and a warm spare (no ROS).

An rclpy executor shares the GIL with the solver; C stages that keep the GIL (executor gaps of up
to 0.1 s, once 0.4 s, measured with the SDP in a thread) would stall it. ProcessSolver has the
signature of solve_relative_pose; the calling thread only waits on a pipe (select with a deadline),
and a solver crash cannot take the node down. Each child is `python -c ...` running _serve(),
speaking length-prefixed pickles over stdin/stdout (no __main__ re-import as with multiprocessing
"spawn"). A child ignores SIGINT/SIGTERM (the parent owns shutdown) and exits on EOF.

Pipelining: submit() queues a request behind the one being solved (written to the child's pipe as
the pipe takes it, also while waiting for a reply), so the child starts on the next input the moment
it has replied, instead of idling while the caller publishes and wakes up; replies come back in
submission order and Call.result() takes one.

Watchdog: solve(..., timeout=s) kills the child when no reply came within s seconds (a stopped or
looping child), promotes the warm spare (a child that has already imported and warmed up the
solver, so a replacement is ready at once) and raises SolverTimeout. A child that dies during a
call is replaced the same way and the call is retried once on the replacement; the calls queued behind
it are re-sent to the replacement, and a call's deadline counts from the moment the child starts on
it. close() never waits
for a call in progress: it kills the children, which makes a blocked call raise SolverClosed.
"""
from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

# sys.path[0] (the cwd for -c) is replaced by the root this package was imported from, so the child
# runs the same copy of relpose_ros as the parent whatever the working directory.
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_CHILD = f"import sys; sys.path[0] = {_ROOT!r}; from relpose_ros.ros.solver_process import _serve; _serve()"
_HEADER = struct.Struct("<Q")  # frame = 8-byte little-endian length + pickle
_PIPE_CHUNK = 1 << 16  # a pipe's default capacity: a larger read buffer only costs its allocation
STARTUP_TIMEOUT_S = 600.0  # a new child imports and warms up the solver, then says "ready"; the first
# start of a fresh install also compiles the kernels (minutes on a slow machine), later starts ~1-3 s


class SolverProcessError(RuntimeError):
    """The child process died or sent garbage."""


class SolverTimeout(SolverProcessError):
    """No reply within the deadline; the child was killed and replaced."""


class SolverClosed(SolverProcessError):
    """close() was called while (or before) the call ran."""


class InputStale(RuntimeError):
    """The child reached the call after its stale_at time and did not solve it."""


@dataclass(frozen=True)
class SolverState:
    """Snapshot for the node's periodic diagnostic."""

    pid: int | None  # the child that serves the next (or current) call
    proc_state: str  # kernel state of that child: R running, S sleeping, T stopped, Z zombie, ? unknown
    busy_s: float | None  # seconds the current call has been waiting, None when idle
    ready: bool  # that child has finished importing and warming up
    spare_pid: int | None
    respawns: int  # children replaced (timeouts + crashes)
    timeouts: int
    crashes: int


def proc_state(pid: int | None) -> str:
    """One-letter kernel state from /proc/<pid>/stat ('?' when unknown)."""
    if pid is None:
        return "?"
    try:
        fd = os.open(f"/proc/{pid}/stat", os.O_RDONLY)  # no file object: this runs before every idle call
        try:
            return os.read(fd, 4096).rsplit(b")", 1)[1].split()[0].decode()
        finally:
            os.close(fd)
    except (OSError, IndexError):
        return "?"


class _Child:
    """One solver child and its pipes. Frames to the child are buffered and written whenever the
    pipe takes them (also while waiting for a reply), so a request queued behind a running solve
    never blocks the caller; replies are read frame by frame against a monotonic deadline."""

    def __init__(self):
        self.proc = subprocess.Popen([sys.executable, "-c", _CHILD], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, close_fds=True)
        self._wfd, self._rfd = self.proc.stdin.fileno(), self.proc.stdout.fileno()
        os.set_blocking(self._wfd, False)
        self._out = bytearray()  # frames not yet taken by the pipe
        self._in = bytearray()  # bytes of replies not yet returned
        self.ready = False

    def wait_ready(self, deadline: float) -> None:
        """Consume the child's "ready" frame (sent after its imports and warm-up solve)."""
        if not self.ready:
            if self.recv(deadline) != "ready":
                raise EOFError("solver process sent no ready frame")
            self.ready = True

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def queue(self, payload: bytes) -> None:
        """Append one frame (a pickled request) and write as much as the pipe takes now."""
        self._out += _HEADER.pack(len(payload)) + payload
        self._flush()

    def recv(self, deadline: float):
        """The next reply frame, unpickled; queued frames are written meanwhile."""
        while True:
            if len(self._in) >= _HEADER.size:
                end = _HEADER.size + _HEADER.unpack_from(self._in)[0]
                if len(self._in) >= end:
                    frame = bytes(self._in[_HEADER.size:end])
                    del self._in[:end]
                    try:
                        return pickle.loads(frame)
                    except Exception as exc:  # noqa: BLE001 - e.g. an exception class that does not unpickle
                        return False, SolverProcessError(f"undecodable reply from the solver process: {exc!r}")
            readable, writable = _wait(self._rfd, self._wfd if self._out else None, deadline)
            if writable:
                self._flush()
            if readable:
                chunk = os.read(self._rfd, _PIPE_CHUNK)
                if not chunk:
                    raise EOFError("solver process closed its output")
                self._in += chunk

    def _flush(self) -> None:
        while self._out:
            try:
                n = os.write(self._wfd, self._out)
            except BlockingIOError:
                return
            except OSError:  # the child is gone: its reply pipe reports it (EOF) to the waiting call
                self._out.clear()
                return
            del self._out[:n]

    def signal_kill(self) -> None:
        """SIGKILL only (works on a stopped child too): its pipes then report EOF to a waiting reader."""
        try:
            self.proc.kill()
        except OSError:
            pass

    def kill(self) -> None:
        """SIGKILL, reap, close the pipes."""
        self.signal_kill()
        try:
            self.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            pass
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass


def _wait(rfd: int, wfd: int | None, deadline: float) -> tuple[bool, bool]:
    """select() on the reply pipe (and the request pipe when wfd) until deadline: (readable, writable).
    Past the deadline it still looks once, so a reply that arrived in time is not taken for a timeout."""
    left = max(0.0, deadline - time.monotonic())
    r, w, _ = select.select([rfd], [] if wfd is None else [wfd], [], left)
    if not (r or w):
        raise TimeoutError
    return bool(r), bool(w)


class Call:
    """A request handed to ProcessSolver.submit(); result() blocks until its reply (or failure)."""

    def __init__(self, solver: ProcessSolver, payload: bytes, timeout: float | None):
        self._solver, self.payload, self.timeout = solver, payload, timeout
        self.child: _Child | None = None  # the child it was queued to
        self.started: float | None = None  # when the child started on it (start-up is not charged)
        self.deadline: float | None = None
        self.attempts = 0  # children that died on it
        self.outcome: tuple | None = None  # (ok, value)

    def result(self):
        """solve_relative_pose's result; raises what it raised, or SolverTimeout, SolverClosed,
        SolverProcessError."""
        ok, value = self._solver._wait_for(self)
        if not ok:
            raise value
        return value

    def queue_on(self, child: _Child) -> None:
        child.queue(self.payload)
        self.child = child

    def start(self, now: float) -> None:
        self.started, self.deadline = now, now + (1e9 if self.timeout is None else self.timeout)


class ProcessSolver:
    """solve_relative_pose in a child process. spare=True keeps a second, warmed-up child ready.

    submit() queues a request and returns at once, so the next input can wait in the child's pipe
    while the current one is solved (the child starts on it without waiting for the caller); replies
    come back in submission order. solve() is submit().result()."""

    def __init__(self, spare: bool = True):
        self._call_lock = threading.RLock()  # guards the calls and the pipes; held while waiting on a reply
        self._state_lock = threading.Lock()  # guards the fields below; never held while blocking
        self._use_spare = spare
        self._closed = False
        self._busy_since: float | None = None
        self._counts = {"respawns": 0, "timeouts": 0, "crashes": 0}
        self._active = _Child()
        self._spare = _Child() if spare else None
        self._calls: deque[Call] = deque()  # submitted, not answered, in the order the child serves them
        self._dead: list[_Child] = []  # killed by close(), pipes still to close

    def __call__(self, f1, f2, **kwargs):
        return self.solve(f1, f2, timeout=None, **kwargs)

    def solve(self, f1, f2, *, timeout: float | None = None, **kwargs):
        """solve_relative_pose(f1, f2, **kwargs) in the child; SolverTimeout after timeout seconds."""
        return self.submit(f1, f2, timeout=timeout, **kwargs).result()

    def submit(self, f1, f2, *, timeout: float | None = None, stale_at: float | None = None, **kwargs) -> Call:
        """Queue solve_relative_pose(f1, f2, **kwargs) for the child and return at once; timeout
        counts from the moment the child starts on it (after the calls submitted before). stale_at
        (time.monotonic(), system-wide): a child that reaches the call later raises InputStale instead
        of solving it."""
        call = Call(self, pickle.dumps((f1, f2, stale_at, kwargs), protocol=pickle.HIGHEST_PROTOCOL), timeout)
        with self._call_lock:
            if self._closed:
                call.outcome = (False, SolverClosed("solver process closed"))
                return call
            self._calls.append(call)
            if len(self._calls) > 1 and self._calls[0].child is self._active:
                call.queue_on(self._active)  # behind the call in progress, which is not disturbed
            else:
                self._send_pending()
        return call

    def state(self) -> SolverState:
        """Non-blocking snapshot (never waits for a call in progress)."""
        with self._state_lock:
            active, spare, busy = self._active, self._spare, self._busy_since
            counts = dict(self._counts)
        pid = None if active is None else active.pid
        return SolverState(pid=pid, proc_state=proc_state(pid), ready=active is not None and active.ready,
                           busy_s=None if busy is None else time.monotonic() - busy,
                           spare_pid=None if spare is None else spare.pid, **counts)

    @property
    def timeouts(self) -> int:
        """Calls that raised SolverTimeout so far (state().timeouts without reading /proc)."""
        with self._state_lock:
            return self._counts["timeouts"]

    def close(self) -> None:
        """Kill every child now (a call in progress raises SolverClosed); does not wait for a call.
        The pipes are closed here when no call is in progress, else by the waiting call's thread."""
        with self._state_lock:
            self._closed = True
            self._dead = [c for c in (self._active, self._spare) if c is not None]
            self._spare = None
        for c in self._dead:
            c.signal_kill()
        if self._call_lock.acquire(blocking=False):
            try:
                self._closed_now()
            finally:
                self._call_lock.release()

    # ------------------------------------------------------------------------------------ internals
    def wait_ready(self, timeout: float = STARTUP_TIMEOUT_S) -> bool:
        """Block until the active child is ready (False if it did not start in time)."""
        with self._call_lock:
            try:
                self._ready_child(time.monotonic() + timeout)
                return True
            except SolverProcessError:
                return False

    def _wait_for(self, call: Call) -> tuple:
        """Serve the calls ahead of `call` and `call` itself; its outcome (ok, value)."""
        with self._call_lock:
            while call.outcome is None:
                self._serve_head()
            return call.outcome

    def _serve_head(self) -> None:
        """Take the oldest call's reply, or settle it: timeout (child killed), crash (retried once on
        the replacement, within its deadline), close. The calls behind it then go to the next child."""
        if self._closed:  # never touch the pipes of closed children (their fds may be reused)
            return self._closed_now()
        head, child = self._calls[0], self._active
        left = None  # a crashed head's time left: the replacement's start-up is not charged to it
        try:
            head.outcome = child.recv(head.deadline)
            self._calls.popleft()
        except TimeoutError:
            self._replace(child, "timeouts")
            self._settle(SolverTimeout(f"no reply within {head.timeout:g} s; solver process "
                                       f"{child.pid} killed and replaced"))
        except (OSError, EOFError) as exc:
            if self._closed:
                return self._closed_now()
            self._replace(child, "crashes")
            head.attempts += 1
            left = head.deadline - time.monotonic()
            if head.attempts > 1 or left <= 0:
                self._settle(SolverProcessError(f"solver process failed: {exc!r}"))
        self._send_pending()
        if left is not None and self._calls and self._calls[0] is head:
            head.deadline = time.monotonic() + left

    def _closed_now(self) -> None:
        """close() was called: every waiting call raises SolverClosed; the children's pipes are closed
        here, by the thread that owns them (close() only killed the processes)."""
        for c in self._dead:
            c.kill()
        self._dead = []
        self._fail_all(SolverClosed("solver process closed during the call"))

    def _settle(self, exc: Exception) -> None:
        self._calls.popleft().outcome = (False, exc)

    def _fail_all(self, exc: Exception) -> None:
        while self._calls:
            self._settle(exc)
        self._set_busy(None)

    def _send_pending(self) -> None:
        """Every waiting call queued to the active child (a ready one, replaced first when it died or
        is stopped, only when a call is not on it yet); the oldest call's clock starts if not yet."""
        if not self._calls:
            return self._set_busy(None)
        if not self._active.ready or any(c.child is not self._active for c in self._calls):
            try:
                child = self._ready_child()
            except SolverProcessError as exc:  # SolverClosed included
                return self._closed_now() if self._closed else self._fail_all(exc)
            for c in self._calls:
                if c.child is not child:
                    c.queue_on(child)
        head = self._calls[0]
        if head.deadline is None:
            head.start(time.monotonic())
        self._set_busy(head.started)

    def _set_busy(self, since: float | None) -> None:
        with self._state_lock:
            self._busy_since = since

    def _ready_child(self, deadline: float | None = None) -> _Child:
        """The active child, replaced first when it died, is stopped (SIGSTOP) or never got ready.

        Start-up time is not charged to a call's deadline."""
        deadline = deadline or time.monotonic() + STARTUP_TIMEOUT_S
        for _ in range(3):
            with self._state_lock:
                if self._closed:
                    raise SolverClosed("solver process closed")
                child = self._active
            if child.alive() and proc_state(child.pid) not in ("T", "t"):
                try:
                    child.wait_ready(deadline)
                    return child
                except (TimeoutError, OSError, EOFError):
                    pass
            self._replace(child, "crashes")
        raise SolverProcessError("solver process failed to start three times")

    def _replace(self, child: _Child, reason: str) -> None:
        """Kill child; the spare (if alive) becomes active and a new spare is started."""
        child.kill()
        fresh = None if self._closed else _Child()
        leftover = []
        with self._state_lock:
            self._counts["respawns"] += 1
            self._counts[reason] += 1
            if self._closed:
                leftover = [fresh]
            elif self._spare is not None and self._spare.alive():
                self._active, self._spare = self._spare, fresh
            else:
                leftover = [self._spare]
                self._active, self._spare = fresh, None
        for c in leftover:
            if c is not None:
                c.kill()
        if self._use_spare and not self._closed and self._spare is None:
            spare = _Child()
            with self._state_lock:
                if self._closed:
                    leftover = spare
                else:
                    self._spare, leftover = spare, None
            if leftover is not None:
                leftover.kill()


# ----------------------------------------------------------------------------------------- child
def _serve() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):  # a group-wide signal must not cut a solve short
        signal.signal(sig, signal.SIG_IGN)
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints of the solver go to stderr, not into the protocol
    from relpose_ros.core import solve_relative_pose
    from relpose_ros.process_setup import prepare_process

    prepare_process()
    _send(out, "ready")
    inp = sys.stdin.buffer
    while True:
        head = inp.read(_HEADER.size)
        if len(head) < _HEADER.size:
            return  # EOF: the parent closed the pipe
        f1, f2, stale_at, kwargs = pickle.loads(inp.read(_HEADER.unpack(head)[0]))
        if stale_at is not None and time.monotonic() > stale_at:
            _send(out, (False, InputStale(f"reached {time.monotonic() - stale_at:.3f} s after its stale_at")))
            continue
        try:
            reply = (True, solve_relative_pose(f1, f2, **kwargs))
        except Exception as exc:  # noqa: BLE001 - sent back and re-raised in the parent
            reply = (False, exc)
        try:
            _send(out, reply)
        except Exception as exc:  # noqa: BLE001 - unpicklable exception
            _send(out, (False, RuntimeError(repr(exc))))


def _send(out, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    out.write(_HEADER.pack(len(data)) + data)
    out.flush()


if __name__ == "__main__":
    _serve()
