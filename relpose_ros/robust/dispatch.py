"""solve_relative_pose(..., robust=mode) dispatch: the consensus estimator, then the caller's solve."""
from __future__ import annotations

from relpose_ros.problem import Problem
from relpose_ros.robust.gnc import run_gnc
from relpose_ros.robust.options import MODES, RobustOptions
from relpose_ros.robust.ransac import run_ransac


def run(problem: Problem, mode: str, solve, weights=None, options: RobustOptions | None = None):
    """Dispatch for solve_relative_pose(robust=mode); solve(f1, f2, weights=...) -> RelPoseResult."""
    opt = options or RobustOptions()
    if mode == "ransac":
        return run_ransac(problem, solve, weights, opt)
    if mode == "gnc":
        return run_gnc(problem, solve, weights, opt)
    raise ValueError(f"unknown robust mode {mode!r}; expected None or one of {MODES}")
