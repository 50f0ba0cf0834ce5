"""Diagnostic level of each result status (relpose_ros.result.STATUSES)."""
from __future__ import annotations

from msg_adapters.ros_messages import ERROR, OK, WARN

from relpose_ros.result import STATUSES

# OK: a certified pose. WARN: a pose that is not proven (published when publish_uncertified).
# ERROR: no pose is published.
LEVELS = {"certified": OK, "uncertified": WARN, "pure_rotation": WARN, "ambiguous": WARN,
          "insufficient_data": ERROR, "invalid_input": ERROR, "solver_failure": ERROR,
          "no_consensus": ERROR, "solver_timeout": ERROR}
assert set(LEVELS) >= set(STATUSES), f"no diagnostic level for {set(STATUSES) - set(LEVELS)}"


def level_for_status(status: str) -> bytes:
    """OK for certified, WARN for solved-but-unproven, ERROR otherwise (unknown statuses too)."""
    return LEVELS.get(status, ERROR)
