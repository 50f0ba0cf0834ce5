"""The one result type of solve_relative_pose()."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relpose_ros.certificate.bound import Certificate

STATUSES = ("certified", "uncertified", "pure_rotation", "ambiguous", "insufficient_data",
            "invalid_input", "solver_failure", "no_consensus", "solver_timeout")


@dataclass(frozen=True)
class RelPoseResult:
    """Relative pose of camera 2 in camera 1 (X1 = R X2 + s t, s > 0, |t| = 1) and its certificate.

    cost: sum_i w_i (t . (f1_i x R f2_i))^2 at (R, t) (seed eq. 3); lower_bound: a valid lower bound
    on the global minimum recomputable by verify_certificate() (None for uncertifiable methods);
    gap = cost - lower_bound; certified only from that bound. candidates: the 4 symmetric solutions
    (seed eq. 21), the returned one chosen by cheirality. inliers: bool mask of the pairs the
    solution and certificate refer to (all True without robust mode).
    """

    R: np.ndarray | None
    t: np.ndarray | None
    cost: float
    lower_bound: float | None
    gap: float | None
    certified: bool
    status: str
    method: str
    candidates: tuple = ()
    num_pairs: int = 0
    inliers: np.ndarray | None = None
    solve_time_s: float = 0.0
    certificate: Certificate | None = None
    info: dict = field(default_factory=dict)

    @property
    def relative_gap(self) -> float | None:
        if self.gap is None or not np.isfinite(self.cost) or self.cost <= 0:
            return None
        return float(self.gap / self.cost)
