"""Per-pair terms of the O(N) passes, shared by the single-purpose kernels (data, geometry,
degeneracy) and the fused fast solve (fast_solve), so each formula exists once."""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.jit import inline


@inline
def unit_row(f, i, out):
    """out[i] = f[i] / |f[i]|; 0 ok, 1 a non-finite entry, 2 norm < 1e-12 (out[i] untouched). One
    division and one square root per row while the squared norm is far from under- and overflow;
    otherwise the row is first divided by its largest |component| (norms of ~1e154 and above would
    overflow)."""
    a, b, c = f[i, 0], f[i, 1], f[i, 2]
    if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
        return 1
    q = a * a + b * b + c * c
    if not 1e-200 < q < 1e200:
        s = max(abs(a), abs(b), abs(c))
        if s == 0.0:
            return 2
        a, b, c = a / s, b / s, c / s
        q = a * a + b * b + c * c
        if np.sqrt(q) * s < 1e-12:
            return 2
    elif q < 1e-24:
        return 2
    inv = 1.0 / np.sqrt(q)
    out[i, 0], out[i, 1], out[i, 2] = a * inv, b * inv, c * inv
    return 0


@inline
def rotate(R, f, i):
    """R f_i as three scalars."""
    return (R[0, 0] * f[i, 0] + R[0, 1] * f[i, 1] + R[0, 2] * f[i, 2],
            R[1, 0] * f[i, 0] + R[1, 1] * f[i, 1] + R[1, 2] * f[i, 2],
            R[2, 0] * f[i, 0] + R[2, 1] * f[i, 1] + R[2, 2] * f[i, 2])


@inline
def cross_row(f1, i, g0, g1, g2):
    """m = f1_i x g, g = R f2_i (seed eq. 2), as three scalars."""
    return f1[i, 1] * g2 - f1[i, 2] * g1, f1[i, 2] * g0 - f1[i, 0] * g2, f1[i, 0] * g1 - f1[i, 1] * g0


@inline
def epipolar_residual(f1, i, g0, g1, g2, t):
    """t . (f1_i x g), g = R f2_i (seed eq. 3)."""
    m0, m1, m2 = cross_row(f1, i, g0, g1, g2)
    return t[0] * m0 + t[1] * m1 + t[2] * m2


@inline
def depth_votes(a, b, c, p, q):
    """(both midpoint depths positive, both negative) from the 2x2 normal equations
    [[a, b], [b, c]] d = (p, q); neither for parallel rays (|det| < 1e-15: undefined). Only the
    signs of d = n / det are needed: n times the sign of det (exact), without branches (the
    outcomes of the wrong candidates are unpredictable)."""
    det = a * c - b * b
    sd = 1.0 if det > 0.0 else -1.0
    n1, n2 = (c * p - b * q) * sd, (a * q - b * p) * sd
    valid = abs(det) >= 1e-15
    return valid & (n1 > 0.0) & (n2 > 0.0), valid & (n1 < 0.0) & (n2 < 0.0)


@inline
def depth_terms(f1, i, g0, g1, g2, t):
    """(a, b, c, p, q) of the midpoint depths d1 f1_i ~= d2 g + t, g = R f2_i: a = |f1|^2,
    b = -f1 . g, c = |g|^2, p = f1 . t, q = -g . t."""
    a = f1[i, 0] * f1[i, 0] + f1[i, 1] * f1[i, 1] + f1[i, 2] * f1[i, 2]
    b = -(f1[i, 0] * g0 + f1[i, 1] * g1 + f1[i, 2] * g2)
    c = g0 * g0 + g1 * g1 + g2 * g2
    p = f1[i, 0] * t[0] + f1[i, 1] * t[1] + f1[i, 2] * t[2]
    q = -(g0 * t[0] + g1 * t[1] + g2 * t[2])
    return a, b, c, p, q


@inline
def cheirality_sign(f1, i, g0, g1, g2, t):
    """1 if the pair's midpoint depths for g = R f2_i and t are both positive, -1 if both
    negative, else 0 (depth_votes)."""
    a, b, c, p, q = depth_terms(f1, i, g0, g1, g2, t)
    pos, neg = depth_votes(a, b, c, p, q)
    return int(pos) - int(neg)


@inline
def sampson_sq(f1, f2, i, E):
    """Squared angular Sampson error of f1_i^T E f2_i = 0 (geometry.residuals.sampson_angular)."""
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
    return r * r / max(den, 1e-300)


@inline
def rotation_sq(f1, f2, i, Ro):
    """|f1_i - Ro f2_i|^2 (the rotation-only model)."""
    d2 = 0.0
    for a in range(3):
        d = f1[i, a] - (Ro[a, 0] * f2[i, 0] + Ro[a, 1] * f2[i, 1] + Ro[a, 2] * f2[i, 2])
        d2 += d * d
    return d2


@inline
def homography_sq(f1, f2, i, H):
    """|f1_i - normalize(H f2_i)|^2 with the sign of H f2_i aligned to f1_i."""
    g0, g1, g2 = rotate(H, f2, i)
    inv = 1.0 / max(math.sqrt(g0 * g0 + g1 * g1 + g2 * g2), 1e-300)
    g0, g1, g2 = g0 * inv, g1 * inv, g2 * inv
    dot = g0 * f1[i, 0] + g1 * f1[i, 1] + g2 * f1[i, 2]
    sg = 1.0 if dot > 0 else (-1.0 if dot < 0 else 0.0)
    d0, d1, d2 = f1[i, 0] - sg * g0, f1[i, 1] - sg * g1, f1[i, 2] - sg * g2
    return d0 * d0 + d1 * d1 + d2 * d2
