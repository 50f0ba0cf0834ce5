"""The per-solve degeneracy statistics (degeneracy.pure_rotation, degeneracy.planar document them):
one pass over the pairs each, plus 3x3 / 9x9 eigenproblems on the data matrix."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.dense import project_so3
from relpose_ros.compiled.jit import kernel


@kernel
def _skew_stack(R):
    """L = -[[r_1]x; [r_2]x; [r_3]x] (9x3): vec([t]x R) = L t."""
    L = np.zeros((9, 3))
    for c in range(3):
        x, y, z = R[0, c], R[1, c], R[2, c]
        L[3 * c + 0, 1], L[3 * c + 0, 2] = z, -y
        L[3 * c + 1, 0], L[3 * c + 1, 2] = -z, x
        L[3 * c + 2, 0], L[3 * c + 2, 1] = y, -x
    return L


@kernel
def m_matrix(CE, R):
    """M(R) = L^T C_E L (seed eq. 1)."""
    L = _skew_stack(R)
    return L.T @ CE @ L


@kernel
def parallax_stats(f1, f2, w, CE, R, t):
    """(R_o, S_rot, S_epi, lambda_2 / lambda_1 of M(R)): the Kabsch rotation of sum w |f1 - R f2|^2,
    its cost, the weighted squared angular Sampson cost of E = [t]x R, the eigenvalue ratio."""
    n = f1.shape[0]
    Cr = np.zeros((3, 3))
    for i in range(n):
        for a in range(3):
            wa = w[i] * f1[i, a]
            for b in range(3):
                Cr[a, b] += wa * f2[i, b]
    Ro = project_so3(Cr)
    E = np.empty((3, 3))  # [t]x R
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    E[:, :] = tx @ R
    s_rot = 0.0
    s_epi = 0.0
    for i in range(n):
        d2 = 0.0
        for a in range(3):
            d = f1[i, a] - (Ro[a, 0] * f2[i, 0] + Ro[a, 1] * f2[i, 1] + Ro[a, 2] * f2[i, 2])
            d2 += d * d
        s_rot += w[i] * d2
        ef0 = E[0, 0] * f2[i, 0] + E[0, 1] * f2[i, 1] + E[0, 2] * f2[i, 2]
        ef1 = E[1, 0] * f2[i, 0] + E[1, 1] * f2[i, 1] + E[1, 2] * f2[i, 2]
        ef2 = E[2, 0] * f2[i, 0] + E[2, 1] * f2[i, 1] + E[2, 2] * f2[i, 2]
        et0 = E[0, 0] * f1[i, 0] + E[1, 0] * f1[i, 1] + E[2, 0] * f1[i, 2]
        et1 = E[0, 1] * f1[i, 0] + E[1, 1] * f1[i, 1] + E[2, 1] * f1[i, 2]
        et2 = E[0, 2] * f1[i, 0] + E[1, 2] * f1[i, 1] + E[2, 2] * f1[i, 2]
        r = f1[i, 0] * ef0 + f1[i, 1] * ef1 + f1[i, 2] * ef2
        g0, g1, g2 = ef0 - r * f1[i, 0], ef1 - r * f1[i, 1], ef2 - r * f1[i, 2]
        h0, h1, h2 = et0 - r * f2[i, 0], et1 - r * f2[i, 1], et2 - r * f2[i, 2]
        den = g0 * g0 + g1 * g1 + g2 * g2 + h0 * h0 + h1 * h1 + h2 * h2
        s_epi += w[i] * (r * r / max(den, 1e-300))
    ev = np.linalg.eigvalsh(m_matrix(CE, R))
    return Ro, s_rot, s_epi, ev[1] / max(ev[0], 1e-300)


@kernel
def homography_dlt(CE):
    """H with f1 ~ H f2 from the 9x9 normal matrix I (x) G2 - (C_E with its Kronecker factors
    swapped), G2 the partial trace of C_E over f1 (degeneracy.planar.homography_dlt)."""
    A = np.empty((9, 9))
    for p in range(9):
        for q in range(9):
            A[p, q] = -CE[3 * (p % 3) + p // 3, 3 * (q % 3) + q // 3]
    for a in range(3):
        for b in range(3):
            g = CE[3 * a, 3 * b] + CE[3 * a + 1, 3 * b + 1] + CE[3 * a + 2, 3 * b + 2]
            for k in range(3):
                A[3 * k + a, 3 * k + b] += g
    _, V = np.linalg.eigh(A)
    return np.ascontiguousarray(V[:, 0]).reshape(3, 3)


@kernel
def homography_cost(f1, f2, w, H):
    """sum_i w_i |f1_i - normalize(H f2_i)|^2 with the sign of H f2_i aligned to f1_i."""
    s = 0.0
    for i in range(f1.shape[0]):
        g0 = H[0, 0] * f2[i, 0] + H[0, 1] * f2[i, 1] + H[0, 2] * f2[i, 2]
        g1 = H[1, 0] * f2[i, 0] + H[1, 1] * f2[i, 1] + H[1, 2] * f2[i, 2]
        g2 = H[2, 0] * f2[i, 0] + H[2, 1] * f2[i, 1] + H[2, 2] * f2[i, 2]
        ng = max(math.sqrt(g0 * g0 + g1 * g1 + g2 * g2), 1e-300)
        g0, g1, g2 = g0 / ng, g1 / ng, g2 / ng
        dot = g0 * f1[i, 0] + g1 * f1[i, 1] + g2 * f1[i, 2]
        sg = 1.0 if dot > 0 else (-1.0 if dot < 0 else 0.0)
        d0, d1, d2 = f1[i, 0] - sg * g0, f1[i, 1] - sg * g1, f1[i, 2] - sg * g2
        s += w[i] * (d0 * d0 + d1 * d1 + d2 * d2)
    return s
