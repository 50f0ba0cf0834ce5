"""The one result type of solve_relative_pose(), and the statuses it can carry."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relpose_ros.certificate.certificate import Certificate

STATUSES = ("certified", "uncertified", "pure_rotation", "ambiguous", "insufficient_data",
            "invalid_input", "solver_failure", "no_consensus", "solver_timeout")
# severity of each status for a consumer (ROS diagnostics level): a pose is fused only at "ok"
SEVERITY = {"certified": "ok", "uncertified": "warn", "pure_rotation": "warn", "ambiguous": "warn",
            "insufficient_data": "error", "invalid_input": "error", "solver_failure": "error",
            "no_consensus": "error", "solver_timeout": "error"}


@dataclass(frozen=True)
class RelPoseResult:
    """Relative pose of camera 2 in camera 1 (X1 = R X2 + s t, s > 0, |t| = 1) and its certificate.

    (R, t) is the published pose: the geometric (Sampson) refinement of the certified algebraic
    optimum when refined is True, else that optimum itself. (R_certified, t_certified): the solver's
    optimum of the algebraic cost sum_i w_i (t . (f1_i x R f2_i))^2 (seed eq. 3); cost is that cost
    there, lower_bound a valid lower bound on its global minimum recomputable by verify_certificate()
    (None for uncertifiable methods), gap = cost - lower_bound: the certificate and gap refer to the
    algebraic problem, never to the refined pose. certified only from that bound and only for a
    non-degenerate status; optimum_certified: the bound certified the solver's optimum before any
    degeneracy relabelling. geometric_cost: the refinement's robust Sampson cost at (R, t);
    refinement_angle_deg: rotation angle from R_certified to R; direction_sigma_deg: 1-sigma angle of
    the translation direction from `covariance` (6x6, position then rotation, the layout of
    local/covariance.py; None when not refined): the geometric cost's Gauss-Newton / sandwich
    covariance with the direction widened where the cost's profile is flatter a few sigma out than
    at the optimum (local.covariance.profile_widened; info["covariance_widening"] the factors).
    candidates: the 4 symmetric solutions (seed eq. 21) of (R, t), the returned one chosen by cheirality.
    alternatives: for status "ambiguous", the other physically valid poses (R, t) that fit the data
    as well within noise (e.g. the twisted pair of a planar scene): the pose is not determined.
    inliers: bool mask of the pairs the published pose explains (all True without robust mode);
    inliers_certified: the pairs the certificate refers to (None: the same as inliers).
    info: diagnostics of the stages (free-form, for people and logs).
    """

    R: np.ndarray | None
    t: np.ndarray | None
    cost: float
    status: str
    method: str
    lower_bound: float | None = None
    gap: float | None = None
    certified: bool = False
    optimum_certified: bool = False
    candidates: tuple = ()
    alternatives: tuple = ()
    num_pairs: int = 0
    inliers: np.ndarray | None = None
    solve_time_s: float = 0.0
    certificate: Certificate | None = None
    info: dict = field(default_factory=dict)
    R_certified: np.ndarray | None = None
    t_certified: np.ndarray | None = None
    inliers_certified: np.ndarray | None = None
    geometric_cost: float | None = None
    refined: bool = False
    refinement_angle_deg: float | None = None
    direction_sigma_deg: float | None = None
    covariance: np.ndarray | None = None

    @property
    def relative_gap(self) -> float | None:
        if self.gap is None or not np.isfinite(self.cost) or self.cost <= 0:
            return None
        return float(self.gap / self.cost)
