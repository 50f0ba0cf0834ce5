"""Minimal 5-point relative pose solvers for the RANSAC hypotheses of robust.py (ROS-free).

five_point_batch: plain numpy, many samples per call, on bearings directly (Stewenius, Engels,
Nister 2006: Groebner basis / action matrix). five_point: OpenCV's Nister solver on one sample,
kept as the reference the tests compare against.
"""
from __future__ import annotations

import numpy as np


def _to_front(f: np.ndarray) -> np.ndarray:
    """Rotation Q with (Q f_i)_z > 0 for a small sample (aligns the mean direction with +z)."""
    m = f.mean(axis=0)
    m /= max(np.linalg.norm(m), 1e-300)
    v = np.cross(m, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(v), m[2]
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    ang = np.arctan2(s, c)
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def five_point(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Up to 10 essential matrices (k, 3, 3) with f1^T E f2 = 0 from 5 pairs (OpenCV's Nister)."""
    import cv2

    if min(f1[:, 2].min(), f2[:, 2].min()) > 0.1:  # usual case: already in front of both cameras
        Q1 = Q2 = np.eye(3)
    else:
        Q1, Q2 = _to_front(f1), _to_front(f2)
    g1, g2 = f1 @ Q1.T, f2 @ Q2.T
    if min(g1[:, 2].min(), g2[:, 2].min()) < 1e-3:
        return np.zeros((0, 3, 3))
    p1, p2 = g1[:, :2] / g1[:, 2:], g2[:, :2] / g2[:, 2:]
    # cv2 convention: x2^T E x1 = 0 for (points1, points2); we pass (camera 2, camera 1).
    E, _ = cv2.findEssentialMat(p2, p1, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=1e9)
    if E is None:
        return np.zeros((0, 3, 3))
    E = E.reshape(-1, 3, 3)
    return np.einsum("ji,kjl,lm->kim", Q1, E, Q2)  # Q1^T E' Q2


# Batched 5-point solver (Stewenius, Engels, Nister 2006: Groebner basis / action matrix). The
# null space of the 5x9 epipolar system gives E = x X + y Y + z Z + W; det E = 0 and
# 2 E E^T E - tr(E E^T) E = 0 are 10 cubics in (x, y, z) over 20 monomials; eliminating the 10
# cubic monomials (10x10 solve) leaves the quotient basis b = (x^2, xy, xz, y^2, yz, z^2, x, y, z, 1)
# in which multiplication by x is a 10x10 matrix M with M b = x b: its real eigenvectors are the
# (up to 10) real solutions. Plain numpy, batched over samples (no per-sample Python call).
def _poly_tables():
    import itertools

    lin = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 0)]  # coefficients of x, y, z, 1
    quad = [(2, 0, 0), (1, 1, 0), (1, 0, 1), (0, 2, 0), (0, 1, 1), (0, 0, 2)] + lin
    cub = [m for m in itertools.product(range(4), repeat=3) if sum(m) == 3] + quad

    def prod(a, b, c):
        T = np.zeros((len(a), len(b), len(c)))
        ci = {m: k for k, m in enumerate(c)}
        for i, p in enumerate(a):
            for j, q in enumerate(b):
                T[i, j, ci[tuple(np.add(p, q))]] = 1.0
        return T.reshape(len(a) * len(b), len(c))

    qi, ci = {m: k for k, m in enumerate(quad)}, {m: k for k, m in enumerate(cub[:10])}
    unit, red = [], []  # x * b_k is basis element j / the eliminated cubic i
    for k, m in enumerate(quad):
        xm = (m[0] + 1, m[1], m[2])
        (unit.append((k, qi[xm])) if xm in qi else red.append((k, ci[xm])))
    return prod(lin, lin, quad), prod(quad, lin, cub), np.array(unit).T, np.array(red).T


_P11, _P21, _ACT_UNIT, _ACT_RED = _poly_tables()


def _mul11(a, b):  # product of linear polynomials (..., 4) -> (..., 10)
    p = a[..., :, None] * b[..., None, :]
    return p.reshape(p.shape[:-2] + (16,)) @ _P11


def _mul21(a, b):  # quadratic (..., 10) times linear (..., 4) -> cubic (..., 20)
    p = a[..., :, None] * b[..., None, :]
    return p.reshape(p.shape[:-2] + (40,)) @ _P21


def _solve_each(A: np.ndarray, B: np.ndarray):
    """Batched A^-1 B; a singular batch member gets NaN instead of failing the batch."""
    try:
        return np.linalg.solve(A, B)
    except np.linalg.LinAlgError:
        out = np.full(B.shape, np.nan)
        for i in range(A.shape[0]):
            try:
                out[i] = np.linalg.solve(A[i], B[i])
            except np.linalg.LinAlgError:
                pass
        return out


def five_point_batch(f1: np.ndarray, f2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All real 5-point essential matrices for B samples at once: f1, f2 (B, 5, 3) bearings (any
    direction, no image-plane projection) -> (Es (B, 10, 3, 3) unit Frobenius norm, valid (B, 10))
    with f1^T E f2 = 0 on each sample; Es[b][valid[b]] are sample b's real roots."""
    B = f1.shape[0]
    Q = (f1[:, :, :, None] * f2[:, :, None, :]).reshape(B, 5, 9)
    E = np.linalg.qr(Q.transpose(0, 2, 1), mode="complete")[0][:, :, 5:9].reshape(B, 3, 3, 4)  # null(Q)
    EEt = _mul11(E[:, :, None], E[:, None]).sum(axis=3)  # (B, 3, 3, 10): sum_k E_ik E_jk
    EEtE = _mul21(EEt[:, :, :, None], E[:, None]).sum(axis=2)  # (B, 3, 3, 20): sum_k EEt_ik E_kj
    trE = _mul21((EEt[:, 0, 0] + EEt[:, 1, 1] + EEt[:, 2, 2])[:, None, None], E)
    r1, r2 = E[:, 1], E[:, 2]
    cross = np.stack([_mul11(r1[:, 1], r2[:, 2]) - _mul11(r1[:, 2], r2[:, 1]),
                      _mul11(r1[:, 2], r2[:, 0]) - _mul11(r1[:, 0], r2[:, 2]),
                      _mul11(r1[:, 0], r2[:, 1]) - _mul11(r1[:, 1], r2[:, 0])], axis=1)
    det = _mul21(cross, E[:, 0]).sum(axis=1)  # (B, 20)
    A = np.concatenate([det[:, None], (2 * EEtE - trE).reshape(B, 9, 20)], axis=1)
    Cr = _solve_each(A[:, :, :10], A[:, :, 10:])  # eliminated cubic_i = -Cr_i . b
    M = np.zeros((B, 10, 10))
    M[:, _ACT_UNIT[0], _ACT_UNIT[1]] = 1.0
    M[:, _ACT_RED[0], :] = -Cr[:, _ACT_RED[1], :]
    bad = ~np.isfinite(M).all(axis=(1, 2))
    M[bad] = 0.0
    w, V = np.linalg.eig(M)
    V = V.real
    with np.errstate(divide="ignore", invalid="ignore"):
        xyz = V[:, 6:9, :] / V[:, 9:10, :]  # (B, 3, 10)
        Es = np.einsum("bijp,bpk->bkij", E[..., :3], xyz) + E[:, None, :, :, 3]
        Es /= np.linalg.norm(Es, axis=(2, 3), keepdims=True)
    valid = (np.abs(w.imag) <= 1e-6 * np.maximum(1.0, np.abs(w.real))) & ~bad[:, None]
    valid &= np.isfinite(Es).all(axis=(2, 3))
    Es[~valid] = 0.0
    return Es, valid
