"""The whole `fast` solve of one pair set in one kernel: validation and the data pass, linear
start, LM, dual certificate, then one pass for the cheirality vote, the epipolar cost and the
degeneracy statistics (the caller, certificate.essential16.fused, documents the contract).

Two passes over the pairs: (1) unit rows of both bearing sets, the weight checks, C_E and the
Kabsch cross-covariance; (2) for R and its reflection P_t R (seed eq. 21): the cheirality counts,
plus the epipolar, Sampson, rotation-only and homography costs (equal for the four candidates).
Scalars come back in one float array, indexed by the constants below."""
from __future__ import annotations

import numpy as np

from relpose_ros.compiled.dense import matmul, trace_scale, vecmat
from relpose_ros.compiled.degeneracy import homography_dlt, kabsch, m_eig_ratio, skew_times
from relpose_ros.compiled.dual import certify
from relpose_ros.compiled.geometry import linear_start_and_spectrum
from relpose_ros.compiled.jit import kernel
from relpose_ros.compiled.lm import refine_lm
from relpose_ros.compiled.data import OK, cross_covariance, essential_data_matrix, validated_pairs
from relpose_ros.compiled.pairs import (depth_terms, depth_votes, epipolar_residual, homography_sq, rotate,
                                        rotation_sq, sampson_sq)

# status codes: data.validated_pairs' verdicts, then too few pairs with positive weight
TOO_FEW = 5
# indices into the scalar output
(STATUS, N_EFF, W_MIN, W_MAX, SCALE, COST_SCALED, RHO, LM_ITERS, NEWTON_ITERS, CHOICE, N_FRONT, COST,
 S_ROT, S_EPI, EIG_RATIO, S_HOM, H_MAX, N_SCALARS) = range(18)
# the arrays after the scalars in the one output buffer (one array to box instead of seven):
# candidates R (4, 3, 3), candidates t (4, 3), R_o, H, eigenvalues of S (16), then lam
R_AT = N_SCALARS
T_AT = R_AT + 36
RO_AT = T_AT + 12
H_AT = RO_AT + 9
EV_AT = H_AT + 9
LAM_AT = EV_AT + 16
# the constant arguments, packed by pack_constants into one float and one int buffer (one argument
# each instead of ~25: the dispatch of a kernel call costs per argument), in this order; SCALARS:
# w_lo, w_hi, LM iterations, LM gradient tolerance, phase-I target, Newton steps
(K_W, K_E0, K_J0, K_T2, K_P_V, K_N, K_W_V, K_A0_V, K_DIRS, K_DIRS_V, K_B, K_NU_ISO, K_A_V, K_COEF_V, K_SCALARS,
 K_P_IJ, K_W_IJ, K_A0_IJ, K_DIRS_IJ, K_A_IJ, K_COEF_IJ, N_CONSTANTS) = range(22)
N_FLOAT_CONSTANTS = K_P_IJ


def pack_constants(floats, ints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(float buffer, int buffer, layout): the arrays flattened one after the other, layout[k] =
    (offset, shape padded with ones to 3 dimensions) of the k-th (floats first, then ints)."""
    layout = np.zeros((len(floats) + len(ints), 4), np.int64)
    bufs = []
    for group, dtype, first in ((floats, np.float64, 0), (ints, np.int64, len(floats))):
        off, parts = 0, []
        for k, a in enumerate(group, first):
            a = np.ascontiguousarray(a, dtype=dtype)
            layout[k] = (off, *a.shape, *(1,) * (3 - a.ndim))
            parts.append(a.reshape(-1))
            off += a.size
        bufs.append(np.concatenate(parts))
    return bufs[0], bufs[1], layout


@kernel
def _v1(buf, layout, k):
    o = layout[k, 0]
    return buf[o:o + layout[k, 1]]


@kernel
def _v2(buf, layout, k):
    o, r, c = layout[k, 0], layout[k, 1], layout[k, 2]
    return buf[o:o + r * c].reshape(r, c)


@kernel
def _v3(buf, layout, k):
    o, a, b, c = layout[k, 0], layout[k, 1], layout[k, 2], layout[k, 3]
    return buf[o:o + a * b * c].reshape(a, b, c)


@kernel
def _pass_data(f1, f2, w, w_lo, w_hi, sc):
    """Pass 1: (u1, u2, C_E, Kabsch cross-covariance) after data.validated_pairs; its verdict and
    the weight range in sc (C_E and the cross-covariance zero unless valid)."""
    u1, u2, status, n_eff, wmin, wmax = validated_pairs(f1, f2, w, w_lo, w_hi)
    sc[STATUS], sc[N_EFF], sc[W_MIN], sc[W_MAX] = status, n_eff, wmin, wmax
    if status != OK:
        return u1, u2, np.zeros((9, 9)), np.zeros((3, 3))
    return u1, u2, essential_data_matrix(u1, u2, w), cross_covariance(u1, u2, w)


@kernel
def _pass_statistics(f1, f2, w, R, t, Ro, H, planar, sc):
    """Pass 2: cheirality counts of (R, +-t) and of its reflection (P_t R, +-t) (seed eq. 21), the
    epipolar cost, the Sampson cost of E = [t]x R, S_rot, S_hom and its largest term. The four
    candidates share the last four: P_t R f2 = 2 t (t . g) - g for g = R f2 only flips the sign of
    the epipolar residual, and [t]x P_t R = -[t]x R (likewise for -t), so their Sampson errors are
    those of E."""
    n_rp, n_rn, n_pp, n_pn = 0, 0, 0, 0  # scalar sums: no stores in the loop, the matrices stay in registers
    cost, s_epi, s_rot, s_hom, h_max = 0.0, 0.0, 0.0, 0.0, 0.0
    E = skew_times(t, R)
    for i in range(f1.shape[0]):
        wi = w[i]
        g0, g1, g2 = rotate(R, f2, i)
        a, b, c, p, q = depth_terms(f1, i, g0, g1, g2, t)
        # P_t R f2 = 2 t (t . g) - g: the same c and q (|t| = 1), b -> -b - 2 (t . g)(f1 . t)
        pos, neg = depth_votes(a, b, c, p, q)
        pos_p, neg_p = depth_votes(a, 2.0 * q * p - b, c, p, q)
        n_rp += pos
        n_rn += neg
        n_pp += pos_p
        n_pn += neg_p
        r = epipolar_residual(f1, i, g0, g1, g2, t)
        cost += wi * r * r
        s_epi += wi * sampson_sq(f1, f2, i, E)
        s_rot += wi * rotation_sq(f1, f2, i, Ro)
        if planar:
            h = wi * homography_sq(f1, f2, i, H)
            s_hom += h
            h_max = max(h_max, h)
    counts = np.array([n_rp, n_rn, n_pp, n_pn])
    k = int(np.argmax(counts))  # first maximum, as the Python vote
    sc[CHOICE], sc[N_FRONT] = k, counts[k]
    sc[COST], sc[S_EPI] = cost, s_epi
    sc[S_ROT], sc[S_HOM], sc[H_MAX] = s_rot, s_hom, h_max


@kernel
def fast_solve(f1, f2, w, need, fk, ik, layout):
    """(out, u1, u2, C_E): the first start of certificate.essential16.pipeline.solve_fast with the
    cheirality vote and the degeneracy statistics at its chosen candidate; out holds the scalars
    (indices above, NaN where not computed), then the arrays at R_AT ... LAM_AT. Stops after pass 1
    unless status is OK and at least `need` pairs have positive weight (status TOO_FEW).
    (fk, ik, layout): the constants (pack_constants, in the K_ order above)."""
    w_lo, w_hi, lm_max_iter, grad_tol, target, cert_max_iter = _v1(fk, layout, K_SCALARS)
    W, E0, J0, T2 = _v2(fk, layout, K_W), _v1(fk, layout, K_E0), _v2(fk, layout, K_J0), _v2(fk, layout, K_T2)
    N, dirs, B = _v2(fk, layout, K_N), _v3(fk, layout, K_DIRS), _v2(fk, layout, K_B)
    P_ij, P_v = _v2(ik, layout, K_P_IJ), _v1(fk, layout, K_P_V)
    W_ij, W_v = _v2(ik, layout, K_W_IJ), _v1(fk, layout, K_W_V)
    A0_ij, A0_v = _v2(ik, layout, K_A0_IJ), _v1(fk, layout, K_A0_V)
    dirs_ij, dirs_v = _v2(ik, layout, K_DIRS_IJ), _v1(fk, layout, K_DIRS_V)
    A_ij, A_v = _v2(ik, layout, K_A_IJ), _v1(fk, layout, K_A_V)
    coef_ij, coef_v = _v2(ik, layout, K_COEF_IJ), _v1(fk, layout, K_COEF_V)
    nu_iso = _v1(fk, layout, K_NU_ISO)
    out = np.zeros(LAM_AT + N.shape[0] - 1)
    sc = out[:N_SCALARS]
    sc[:] = np.nan
    Rs, ts = out[R_AT:T_AT].reshape(4, 3, 3), out[T_AT:RO_AT].reshape(4, 3)
    u1, u2, C, Cr = _pass_data(f1, f2, w, w_lo, w_hi, sc)
    if sc[STATUS] != OK:
        return out, u1, u2, C
    if sc[N_EFF] < need:
        sc[STATUS] = TOO_FEW
        return out, u1, u2, C
    s = trace_scale(C)
    CEs = C * s
    R0, t0, spectrum = linear_start_and_spectrum(C, W)
    R, t, lm_iters = refine_lm(CEs, R0, t0, E0, J0, T2, int(lm_max_iter), grad_tol)
    e = skew_times(t, R).T.copy().reshape(9)  # vec([t]x R), column-major
    rho, lam, ev, newton = certify(CEs, R, t, target, int(cert_max_iter), s * spectrum[1], E0, P_ij, P_v, N, W_ij,
                                   W_v, A0_ij, A0_v, dirs, dirs_ij, dirs_v, B, nu_iso, A_ij, A_v, coef_ij, coef_v)
    Pt = 2.0 * np.outer(t, t) - np.eye(3)
    PR = matmul(Pt, R)
    for k in range(4):
        Rs[k] = R if k < 2 else PR
        ts[k] = t if k % 2 == 0 else -t
    out[EV_AT:LAM_AT], out[LAM_AT:] = ev, lam
    Ro = kabsch(Cr)
    planar = sc[N_EFF] >= 9
    H = homography_dlt(C) if planar else np.zeros((3, 3))
    out[RO_AT:H_AT], out[H_AT:EV_AT] = Ro.reshape(9), H.reshape(9)
    _pass_statistics(u1, u2, w, R, t, Ro, H, planar, sc)
    sc[SCALE], sc[COST_SCALED], sc[RHO] = s, vecmat(e, CEs) @ e, rho
    sc[LM_ITERS], sc[NEWTON_ITERS] = lm_iters, newton
    sc[EIG_RATIO] = m_eig_ratio(C, Rs[int(sc[CHOICE])])
    return out, u1, u2, C
