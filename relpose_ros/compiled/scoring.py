"""Angular Sampson errors (geometry.residuals.sampson_angular) and the MSAC scores of many
essential-matrix hypotheses in one pass over the pairs (robust.consensus documents the score): the
error of each pair is formed and truncated on the fly, so no (hypotheses x pairs) array exists."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.jit import inline, kernel


@kernel
def msac_scores(f1, f2, Es, th2):
    """(k,) sum_i min(e_i^2, th2) for hypotheses Es (k, 3, 3) on unit bearings f1, f2 (N, 3):
    e^2 = r^2 / (|E f2|^2 + |E^T f1|^2 - 2 r^2), r = f1^T E f2 (geometry.residuals.sampson_angular
    with |P1 E f2|^2 = |E f2|^2 - r^2 for a unit f1, likewise for f2)."""
    k, n = Es.shape[0], f1.shape[0]
    E9 = np.empty((9, k))  # hypotheses in the inner loop: independent sums, SIMD over hypotheses
    for h in range(k):
        for a in range(3):
            for b in range(3):
                E9[3 * a + b, h] = Es[h, a, b]
    out = np.zeros(k)
    for i in range(n):
        a0, a1, a2 = f1[i, 0], f1[i, 1], f1[i, 2]
        b0, b1, b2 = f2[i, 0], f2[i, 1], f2[i, 2]
        for h in range(k):
            g0 = E9[0, h] * b0 + E9[1, h] * b1 + E9[2, h] * b2
            g1 = E9[3, h] * b0 + E9[4, h] * b1 + E9[5, h] * b2
            g2 = E9[6, h] * b0 + E9[7, h] * b1 + E9[8, h] * b2
            h0 = E9[0, h] * a0 + E9[3, h] * a1 + E9[6, h] * a2
            h1 = E9[1, h] * a0 + E9[4, h] * a1 + E9[7, h] * a2
            h2 = E9[2, h] * a0 + E9[5, h] * a1 + E9[8, h] * a2
            r = a0 * g0 + a1 * g1 + a2 * g2
            r2 = r * r
            den = g0 * g0 + g1 * g1 + g2 * g2 + h0 * h0 + h1 * h1 + h2 * h2 - 2.0 * r2
            out[h] += min(r2 / max(den, 1e-300), th2)
    return out


@inline
def _sampson_angular(f1, i, f2, j, E):
    """|r| / sqrt(|E b - r a|^2 + |E^T a - r b|^2), r = a^T E b, for a = f1[i], b = f2[j]."""
    a0, a1, a2 = f1[i, 0], f1[i, 1], f1[i, 2]
    b0, b1, b2 = f2[j, 0], f2[j, 1], f2[j, 2]
    g0 = E[0, 0] * b0 + E[0, 1] * b1 + E[0, 2] * b2
    g1 = E[1, 0] * b0 + E[1, 1] * b1 + E[1, 2] * b2
    g2 = E[2, 0] * b0 + E[2, 1] * b1 + E[2, 2] * b2
    h0 = E[0, 0] * a0 + E[1, 0] * a1 + E[2, 0] * a2
    h1 = E[0, 1] * a0 + E[1, 1] * a1 + E[2, 1] * a2
    h2 = E[0, 2] * a0 + E[1, 2] * a1 + E[2, 2] * a2
    r = a0 * g0 + a1 * g1 + a2 * g2
    g0, g1, g2 = g0 - r * a0, g1 - r * a1, g2 - r * a2
    h0, h1, h2 = h0 - r * b0, h1 - r * b1, h2 - r * b2
    den = (g0 * g0 + g1 * g1 + g2 * g2) + (h0 * h0 + h1 * h1 + h2 * h2)
    return abs(r) / np.sqrt(max(den, 1e-300))


@kernel
def sampson_angular(f1, f2, E):
    """(N,) angular Sampson errors |r| / sqrt(|E f2 - r f1|^2 + |E^T f1 - r f2|^2), r = f1^T E f2
    (geometry.residuals.sampson_angular)."""
    out = np.empty(f1.shape[0])
    for i in range(f1.shape[0]):
        out[i] = _sampson_angular(f1, i, f2, i, E)
    return out


@kernel
def permuted_inliers(f1, f2, perms, E, th):
    """(k,) counts #{i : e(f1_i, f2_perms[k, i]) <= th} of the pairings perms (k, N), e the angular
    Sampson error of sampson_angular (the same arithmetic): the support test's shuffled pairs and,
    with the identity row, the model's own inliers."""
    out = np.zeros(perms.shape[0], np.int64)
    for k in range(perms.shape[0]):
        for i in range(f1.shape[0]):
            if _sampson_angular(f1, i, f2, perms[k, i], E) <= th:
                out[k] += 1
    return out
