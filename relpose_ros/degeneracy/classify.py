"""Degenerate configurations, decided after the solve: pure rotation and several global minima.

classify() runs the tests in order: n <= 5 pairs (the 5-point problem has up to 10 exact solutions:
ambiguous), pure rotation (pure_rotation.py), a certified optimal face larger than the 4 symmetric
solutions (Certificate.solution_rank > 4: the certificate cannot exclude other global minima),
a plane with a second physically valid minimum (planar.py). relabelled() applies the verdict to a
result: a degenerate result is never certified.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from relpose_ros.degeneracy.planar import planar_test, second_minimum
from relpose_ros.degeneracy.pure_rotation import least_squares_translation, parallax_test
from relpose_ros.degeneracy.stats import ALPHA
from relpose_ros.geometry.cheirality import cheirality_counts
from relpose_ros.geometry.essential import symmetric_candidates
from relpose_ros.problem import Problem, epipolar_cost

MAX_SOLUTION_RANK = 4  # the 4 symmetric solutions (seed eq. 21) span the optimal face of a unique optimum


class Degeneracy(NamedTuple):
    """Outcome of classify(): status None means "generic" (keep the solver's status)."""

    status: str | None
    info: dict  # the tests' figures
    R: np.ndarray | None = None  # rotation to report instead (pure rotation)
    t: np.ndarray | None = None
    alternatives: tuple = ()  # other physically valid (R, t) within noise (ambiguous)


def classify(problem: Problem, R: np.ndarray, t: np.ndarray, solution_rank: int | None = None,
             alpha: float = ALPHA, stats: tuple | None = None) -> Degeneracy:
    """Pure rotation first (its rotation is well determined), then ambiguity; else generic.
    stats: (parallax sums, homography) already computed at (R, t) by a fused solve
    (certificate.essential16.pipeline.FusedSolve), else computed here."""
    sums, homography = stats or (None, None)
    n = problem.num_effective
    if n <= 5:
        return Degeneracy("ambiguous", {"degeneracy": f"{n} pairs <= 5: up to 10 exact solutions"})
    info = parallax_test(problem, R, t, alpha, sums)
    R_o, t_fit = info.pop("R_rot"), info.pop("t_fit")
    if info["pure_rotation"]:
        info.update(degeneracy="pure rotation: rotation-only model explains the data",
                    rotation_globally_optimal="Kabsch minimizer of sum w |f1 - R f2|^2 (closed form)",
                    translation_observable=False)
        return Degeneracy("pure_rotation", info, R_o, _rotation_translation(problem, R_o, t_fit))
    if solution_rank is not None and solution_rank > MAX_SOLUTION_RANK:
        info["degeneracy"] = f"certified optimal face of rank {solution_rank} > {MAX_SOLUTION_RANK}"
        return Degeneracy("ambiguous", info)
    pl = planar_test(problem, info["epipolar_sampson_cost"], alpha, homography)
    H = pl.pop("H", None)
    info.update(pl)
    if pl["planar"]:
        sm = second_minimum(problem, R, t, H)
        alternative = sm.pop("alternative", None)
        info.update(sm)
        if sm["ambiguous"]:
            info["degeneracy"] = "planar scene: a second physically valid pose (the twisted pair)"
            return Degeneracy("ambiguous", info, alternatives=(alternative,))
    return Degeneracy(None, info)


def _rotation_translation(problem: Problem, R_o: np.ndarray, t_fit: np.ndarray | None) -> np.ndarray:
    """The unit t reported with a pure rotation: the Sampson fit's (signed for the most pairs in front
    of both cameras with R_o), else the algebraic least-squares one for R_o."""
    if t_fit is None:
        return least_squares_translation(problem, R_o)
    t = t_fit / np.linalg.norm(t_fit)
    front, back = cheirality_counts(problem.f1, problem.f2, R_o, t)
    return t if front >= back else -t


def relabelled(problem: Problem, fields: dict, stats: tuple | None = None) -> dict:
    """classify() applied to the fields (RelPoseResult keywords) of a solver result: never
    certified when degenerate. stats: as classify()'s, at (fields["R"], fields["t"]).

    pure_rotation: R is replaced by the Kabsch rotation, t (unobservable) by the translation of the
    least-squares Sampson fit the parallax test confirmed on (else the algebraic least-squares unit vector
    for the Kabsch rotation); the certificate is kept (it still bounds the epipolar cost) but certified=False.
    ambiguous: (R, t) kept, the other candidate poses in alternatives, certified=False.
    """
    if fields["R"] is None or fields["status"] in ("insufficient_data", "invalid_input", "solver_failure"):
        return fields
    rank = fields["certificate"].solution_rank(problem) if fields.get("certified") else None
    d = classify(problem, fields["R"], fields["t"], rank, stats=stats)
    info = dict(fields.get("info", {}), **d.info)
    if d.status is None:
        return {**fields, "info": info}
    if d.status == "ambiguous":
        return {**fields, "certified": False, "status": "ambiguous", "alternatives": d.alternatives, "info": info}
    f = epipolar_cost(problem, d.R, d.t)
    lb = fields.get("lower_bound")
    return {**fields, "R": d.R, "t": d.t, "cost": f, "gap": None if lb is None else f - lb, "certified": False,
            "status": "pure_rotation", "candidates": tuple(symmetric_candidates(d.R, d.t)), "info": info}
