"""Bounded keep-newest queue served by worker threads (no ROS; callbacks injected).

    w = BoundedWorker(process=solve_and_publish, queue_size=1, on_drop=count_drop, threads=1)
    w.start(); w.submit(job) ...; w.wait_idle(5.0); w.stop()

submit() never blocks: when the queue is full the OLDEST queued item is dropped (counted, on_drop
called), so queue_size=1 always keeps only the newest input. An idle thread takes the oldest queued
item; with several threads items are processed concurrently and may finish out of order. Items
being processed are never interrupted. stop() discards what is still queued (counted as dropped)
and joins the threads.

Two-stage items: process(item) may return a callable that completes it (e.g. takes a result that
is being computed elsewhere and publishes it). The thread then first starts the next queued item,
if there is one, and completes the previous one after that, so a solver can start on the next
input while the thread publishes; items are completed in the order they were taken.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any
from collections.abc import Callable


@dataclass(frozen=True)
class WorkerStats:
    submitted: int  # == dropped + processed + pending
    dropped: int
    processed: int  # process() returned or raised
    failed: int  # process() raised (on_error called)
    pending: int  # queued + in progress
    threads: int = 1


class BoundedWorker:
    def __init__(self, process: Callable[[Any], None], queue_size: int = 1,
                 on_drop: Callable[[Any], None] | None = None,
                 on_error: Callable[[Any, BaseException], None] | None = None, name: str = "relpose-worker",
                 threads: int = 1):
        if queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        if threads < 1:
            raise ValueError("threads must be >= 1")
        self._process, self._on_drop, self._on_error = process, on_drop, on_error
        self._queue: deque = deque()
        self._size = queue_size
        self._cond = threading.Condition()
        self._busy = 0  # items in progress
        self._stopping = False
        self._counts = {"submitted": 0, "dropped": 0, "processed": 0, "failed": 0}
        self._threads = [threading.Thread(target=self._run, name=name if threads == 1 else f"{name}-{k}", daemon=True)
                         for k in range(threads)]

    def start(self) -> None:
        for th in self._threads:
            th.start()

    def submit(self, item) -> bool:
        """Queue item; returns False if an older item was dropped to make room (or if stopping)."""
        dropped = []
        with self._cond:
            self._counts["submitted"] += 1
            if self._stopping:
                dropped.append(item)
            else:
                while len(self._queue) >= self._size:
                    dropped.append(self._queue.popleft())
                self._queue.append(item)
                self._cond.notify_all()
            self._counts["dropped"] += len(dropped)
        self._notify_drops(dropped)
        return not dropped

    def stats(self) -> WorkerStats:
        with self._cond:
            return WorkerStats(pending=len(self._queue) + self._busy, threads=len(self._threads), **self._counts)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until nothing is queued or in progress; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._queue and not self._busy, timeout)

    def stop(self, timeout: float | None = 10.0) -> bool:
        """Discard queued items (counted as dropped), let the current ones finish, join (timeout for all
        threads together). True if every thread joined."""
        with self._cond:
            self._stopping = True
            dropped = list(self._queue)
            self._queue.clear()
            self._counts["dropped"] += len(dropped)
            self._cond.notify_all()
        self._notify_drops(dropped)
        deadline = None if timeout is None else time.monotonic() + timeout
        for th in self._threads:
            if th.is_alive() and threading.current_thread() is not th:
                th.join(None if deadline is None else max(0.0, deadline - time.monotonic()))
        return not any(th.is_alive() for th in self._threads)

    # ------------------------------------------------------------------------------------ internals
    def _notify_drops(self, items) -> None:
        if self._on_drop is not None:
            for it in items:
                self._on_drop(it)

    def _report(self, item, exc) -> None:
        if self._on_error is not None:
            try:
                self._on_error(item, exc)
            except Exception:  # noqa: BLE001 - an error reporter must not kill the worker
                pass

    def _next(self, wait: bool = True):
        """(item, True) from the queue; (None, True) when empty and not wait; (None, False) when stopping."""
        with self._cond:
            if wait:
                self._cond.wait_for(lambda: self._queue or self._stopping)
            if self._stopping or not self._queue:
                return None, not self._stopping
            self._busy += 1
            return self._queue.popleft(), True

    def _run(self) -> None:
        held = None  # the started item whose completion is still to be called: (item, complete)
        while True:
            item, ok = self._next(wait=held is None)
            started = None if item is None else self._start(item)
            if held is not None:
                self._complete(*held)
            held = started
            if not ok:
                return

    def _start(self, item):
        """process(item); (item, completion) when it returned one, else None (the item is done)."""
        ok, more = self._guarded(item, self._process, item)
        if ok and callable(more):
            return item, more
        self._done(failed=not ok)

    def _complete(self, item, complete) -> None:
        self._done(failed=not self._guarded(item, complete)[0])

    def _guarded(self, item, fn, *args) -> tuple:
        """(True, fn(*args)), or (False, None) after reporting what it raised."""
        try:
            return True, fn(*args)
        except BaseException as exc:  # noqa: BLE001 - the worker must survive any job
            self._report(item, exc)
            return False, None

    def _done(self, failed: bool) -> None:
        with self._cond:
            self._busy -= 1
            self._counts["processed"] += 1
            self._counts["failed"] += int(failed)
            self._cond.notify_all()
