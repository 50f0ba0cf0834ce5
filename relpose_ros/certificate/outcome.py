"""What one certification attempt returns, whichever formulation made it."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relpose_ros.certificate.certificate import Certificate


@dataclass(frozen=True)
class Certified:
    """A solution (R, t), its cost, and a lower bound valid whatever the solver said."""

    R: np.ndarray
    t: np.ndarray
    cost: float
    lower_bound: float
    certificate: Certificate
    info: dict = field(default_factory=dict)
