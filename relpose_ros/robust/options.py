"""Options of the robust estimators (thresholds in radians of angular Sampson error)."""
from __future__ import annotations

from dataclasses import dataclass

MODES = ("ransac", "gnc")


@dataclass(frozen=True)
class RobustOptions:
    threshold: float = 2.5e-3  # rad, angular Sampson error (inlier if e <= threshold)
    confidence: float = 0.999
    max_iterations: int = 2000
    min_iterations: int = 20
    seed: int = 0
    rotation_gate: float = 0.5  # rotation-only consensus is tested if >= this fraction of the epipolar one
    rotation_threshold_factor: float = 1.7
    rotation_outlier_factor: float = 4.0  # pairs beyond this x the rotation threshold leave the parallax test
    lo_iterations: int = 3
    reconsensus: int = 2  # extra solves re-selecting inliers with the solver's own solution
    gnc_factor: float = 1.4
    gnc_max_iterations: int = 60
