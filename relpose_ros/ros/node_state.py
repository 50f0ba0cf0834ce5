"""The node's periodic "<node name>: state" diagnostic (diagnostic_updater style), as a pure function.

Level: ERROR while a solve has run longer than solve_timeout or the solver child is stopped or
gone; WARN when solver timeouts, solver replacements or middleware losses happened since the
previous report; OK otherwise. Values are the NodeStats counters, the solver child and ages.
"""
from __future__ import annotations

import math

from msg_adapters.ros_messages import ERROR, OK, WARN, state_diagnostic

FAILED_PROC_STATES = ("T", "t", "Z", "X")  # stopped, traced, zombie, dead: the child cannot answer
STATE_KEYS = ("received", "answered", "published", "unpublished", "rejected", "failed", "timeouts",
              "queue_dropped", "dropped_replaced", "dropped_stale", "dds_lost", "pending", "busy_s",
              "last_answer_age_s", "solver_pid", "solver_proc_state", "spare_pid", "solver_respawns",
              "uptime_s")


def _sec(x) -> str:
    return "nan" if x is None or not math.isfinite(x) else f"{x:.3f}"


def state_values(stats, solver, busy_s, last_answer_age_s, uptime_s) -> dict:
    """{key: str} in STATE_KEYS order."""
    return {"received": stats.received, "answered": stats.answered, "published": stats.published,
            "unpublished": stats.unpublished, "rejected": stats.rejected, "failed": stats.failed,
            "timeouts": stats.timeouts, "queue_dropped": stats.queue_dropped,
            "dropped_replaced": stats.dropped, "dropped_stale": stats.stale, "dds_lost": stats.dds_lost,
            "pending": stats.pending, "busy_s": _sec(busy_s), "last_answer_age_s": _sec(last_answer_age_s),
            "solver_pid": "in-thread" if solver is None else solver.pid or "none",
            "solver_proc_state": "-" if solver is None else solver.proc_state,
            "spare_pid": "-" if solver is None else solver.spare_pid or "none",
            "solver_respawns": 0 if solver is None else solver.respawns, "uptime_s": _sec(uptime_s)}


def state_level(stats, prev, solver, busy_s, solve_timeout) -> tuple[bytes, str]:
    """(level, message) of the state diagnostic."""
    busy = "idle" if busy_s is None else f"solving for {busy_s:.2f} s"
    if busy_s is not None and busy_s > solve_timeout:
        return ERROR, f"solve running for {busy_s:.2f} s > solve_timeout {solve_timeout:g} s"
    if solver is not None and solver.proc_state in FAILED_PROC_STATES:
        return ERROR, f"solver process {solver.pid} is in state {solver.proc_state} ({busy})"
    if prev is not None:
        news = [(stats.timeouts - prev.timeouts, "solver timeouts"),
                (stats.dds_lost - prev.dds_lost, "inputs lost by the middleware")]
        news = [f"{n} {what}" for n, what in news if n > 0]
        if news:
            return WARN, ", ".join(news) + f" since the last report ({busy})"
    return OK, f"{busy}; {stats.received} received, {stats.answered} answered, {stats.queue_dropped} dropped"


def state_status(node_name: str, stats, prev, solver, *, busy_s, last_answer_age_s, uptime_s,
                 solve_timeout):
    """DiagnosticStatus '<node_name>: state'."""
    level, message = state_level(stats, prev, solver, busy_s, solve_timeout)
    return state_diagnostic(f"{node_name}: state", node_name, level, message,
                            state_values(stats, solver, busy_s, last_answer_age_s, uptime_s))
