"""The certificate carried by a result: enough to recompute the bound from the data alone."""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from relpose_ros import linalg
from relpose_ros.certificate.bound import lower_bound
from relpose_ros.certificate.essential16 import form as essential16
from relpose_ros.certificate.shor40 import lifting as shor40
from relpose_ros.certificate.shor40.multipliers import certificate_matrix as shor40_matrix
from relpose_ros.problem import Problem

NULL_TOL = 1e-12  # relative eigenvalue threshold of S's numerical null space: between the smallest
#  complement eigenvalue of unique optima and that of noise-free planar twofold optima (docs/bench_fast.md)


class Formulation(str, Enum):
    """Which QCQP the multipliers belong to."""

    SEED40 = "seed40"  # the seed's 40 lifted variables, 505 independent redundant constraints
    ESSENTIAL16 = "essential16"  # [h, vec(E), t, q], 29 redundant constraints (fast path)

    @property
    def norm_sq(self) -> float:
        """|z|^2 on every feasible point of the formulation."""
        return shor40.NORM_SQ if self is Formulation.SEED40 else essential16.NORM_SQ


@dataclass(frozen=True)
class Certificate:
    """Dual multipliers (rho, lam) of one formulation and what they proved.

    min_eigenvalue: lambda_min(S) when the result was made; null_dim: eigenvalues of S within
    NULL_TOL of its largest (the dimension of the face every global minimizer lies in; None if not
    computed); weights: the per-pair weights of the objective (None: all 1).
    """

    formulation: Formulation
    rho: float
    multipliers: np.ndarray
    min_eigenvalue: float
    weights: np.ndarray | None = None
    null_dim: int | None = None

    def matrix(self, problem: Problem) -> np.ndarray:
        """S(rho, lam) built from the problem's data."""
        lam = np.asarray(self.multipliers, float)
        if self.formulation is Formulation.ESSENTIAL16:
            return essential16.certificate_matrix(essential16.objective(problem.essential_data), self.rho, lam)
        return shor40_matrix(shor40.objective_matrix(shor40.data_matrix(problem)), self.rho, lam)

    def eigenvalues(self, problem: Problem) -> np.ndarray:
        return linalg.eigvalsh(self.matrix(problem))

    def verify(self, problem: Problem) -> float:
        """The lower bound recomputed from the problem's data and the multipliers alone."""
        return lower_bound(self.rho, self.eigenvalues(problem), self.formulation.norm_sq)

    def solution_rank(self, problem: Problem) -> int:
        """Dimension of the certified optimal face in the seed's units (4 = the 4 symmetric
        solutions of seed eq. 21 span it: the optimum is unique up to symmetry). In the 16-variable
        form the 4 lifts span 3 dimensions, so one is added."""
        null = self.null_dim
        if null is None:
            ev = self.eigenvalues(problem)
            null = int(np.sum(ev <= NULL_TOL * ev[-1]))
        return null + (1 if self.formulation is Formulation.ESSENTIAL16 else 0)
