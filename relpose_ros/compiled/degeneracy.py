"""The per-solve degeneracy statistics (degeneracy.pure_rotation, degeneracy.planar document them):
one pass over the pairs each, plus 3x3 / 9x9 eigenproblems on the data matrix."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.dense import matmul, matmul_tn, project_so3, skew_times
from relpose_ros.compiled.eigen import eigh_small
from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.data import cross_covariance
from relpose_ros.compiled.pairs import cross_row, homography_sq, rotate, rotation_sq, sampson_sq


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
    return matmul_tn(L, matmul(CE, L))


@kernel
def m_from_pairs(f1, f2, R, w):
    """M(R) = sum w m m^T, m = f1 x R f2 (seed eq. 1-2), summed from the bearings (upper triangle
    mirrored): no cancellation, unlike L^T C_E L at small residuals."""
    M = np.zeros((3, 3))
    for i in range(f1.shape[0]):
        g0, g1, g2 = rotate(R, f2, i)
        m0, m1, m2 = cross_row(f1, i, g0, g1, g2)
        M[0, 0] += w[i] * m0 * m0
        M[0, 1] += w[i] * m0 * m1
        M[0, 2] += w[i] * m0 * m2
        M[1, 1] += w[i] * m1 * m1
        M[1, 2] += w[i] * m1 * m2
        M[2, 2] += w[i] * m2 * m2
    M[1, 0], M[2, 0], M[2, 1] = M[0, 1], M[0, 2], M[1, 2]
    return M


@kernel
def kabsch(Cr):
    """The rotation maximizing tr(R^T Cr), Cr = sum w f1 f2^T: the Kabsch minimizer of sum w |f1 - R f2|^2."""
    return project_so3(Cr)


@kernel
def m_eig_ratio(CE, R):
    """lambda_2 / lambda_1 of M(R)."""
    ev = np.linalg.eigvalsh(m_matrix(CE, R))
    return ev[1] / max(ev[0], 1e-300)


@kernel
def parallax_stats(f1, f2, w, CE, R, t):
    """(R_o, S_rot, S_epi, lambda_2 / lambda_1 of M(R)): the Kabsch rotation of sum w |f1 - R f2|^2,
    its cost, the weighted squared angular Sampson cost of E = [t]x R, the eigenvalue ratio."""
    n = f1.shape[0]
    Ro = kabsch(cross_covariance(f1, f2, w))
    E = skew_times(t, R)
    s_rot = 0.0
    s_epi = 0.0
    for i in range(n):
        s_rot += w[i] * rotation_sq(f1, f2, i, Ro)
        s_epi += w[i] * sampson_sq(f1, f2, i, E)
    return Ro, s_rot, s_epi, m_eig_ratio(CE, R)


@kernel
def parallax_residuals(f1, f2, Ro, R, t):
    """(N,) |f1_i - Ro f2_i|^2 and (N,) squared angular Sampson errors of E = [t]x R."""
    n = f1.shape[0]
    E = skew_times(t, R)
    r2, e2 = np.empty(n), np.empty(n)
    for i in range(n):
        r2[i] = rotation_sq(f1, f2, i, Ro)
        e2[i] = sampson_sq(f1, f2, i, E)
    return r2, e2


@kernel
def capped_sums(r2, e2, w, x_rot, x_epi, floor, scale):
    """(sum min(w r2, 2 s2 x_rot), sum min(w e2, s2 x_epi)) with the noise variance per unit weight
    s2 = max(scale median(w e2), floor) (degeneracy.stats.capped_parallax_F)."""
    we = w * e2
    s2 = max(scale * np.median(we), floor)
    cap_r, cap_e = 2.0 * s2 * x_rot, s2 * x_epi
    s_rot, s_epi = 0.0, 0.0
    for i in range(r2.shape[0]):
        s_rot += min(w[i] * r2[i], cap_r)
        s_epi += min(we[i], cap_e)
    return s_rot, s_epi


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
    _, V = eigh_small(A)
    return np.ascontiguousarray(V[:, 0]).reshape(3, 3)


@kernel
def homography_residuals(f1, f2, H):
    """(N,) |f1_i - normalize(H f2_i)|^2 with the sign of H f2_i aligned to f1_i."""
    out = np.empty(f1.shape[0])
    for i in range(f1.shape[0]):
        out[i] = homography_sq(f1, f2, i, H)
    return out


@kernel
def homography_cost(f1, f2, w, H):
    """sum_i w_i |f1_i - normalize(H f2_i)|^2 with the sign of H f2_i aligned to f1_i."""
    s = 0.0
    for i in range(f1.shape[0]):
        s += w[i] * homography_sq(f1, f2, i, H)
    return s
