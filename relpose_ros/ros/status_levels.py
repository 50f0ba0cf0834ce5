"""Diagnostic level of each result status (relpose_ros.result.SEVERITY)."""
from __future__ import annotations

from msg_adapters.ros_messages import ERROR, OK, WARN

from relpose_ros.result import SEVERITY

# OK: a certified pose. WARN: a pose that is not proven (published when publish_uncertified).
# ERROR: no pose is published.
LEVELS = {status: {"ok": OK, "warn": WARN, "error": ERROR}[sev] for status, sev in SEVERITY.items()}


def level_for_status(status: str) -> bytes:
    """OK for certified, WARN for solved-but-unproven, ERROR otherwise (unknown statuses too)."""
    return LEVELS.get(status, ERROR)
