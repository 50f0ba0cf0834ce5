"""Local starts for the fast path: many essential-matrix candidates, screened cheaply.

From the single linear start (smallest eigenvector of C_E, projected) the local solver ends in a wrong
local minimum on a sizeable fraction of hard instances (sigma = 2 px, N = 8, FOV 60 deg; docs/bench_fast.md). The global
minimum e* = vec(E*) has a tiny e*^T C_E e*, so it lies close to the span of the few smallest
eigenvectors of C_E. This module samples that span, as the 7-point algorithm does with the 2-dimensional
null space (Hartley and Zisserman, Multiple View Geometry, 2nd ed., §11.1.2) and the 5-point algorithm
with the 4-dimensional one (Nistér, TPAMI 2004), here on the 3 smallest eigenvectors: unit
combinations on a Fibonacci half-sphere, each projected to the essential manifold (decomposition of
Hartley and Zisserman §9.6.2). Reduced costs at the projected points rank the basins poorly
(experiments/fast_starts.py), so every candidate gets 2 vectorized Levenberg-Marquardt steps on
SO(3) x S^2 (the canonical-frame parametrization of local_solvers.refine_lm_essential: R = U V^T,
t = U e3, constant Jacobian at the canonical point), the best few 2 more, and the survivors are
returned best first. A multi-start with a cheap batched pre-descent is the standard remedy for
local minima of this objective (Kneip and Lynen, ICCV 2013, restart their eigensolver from several
rotations; Briales et al. CVPR 2018 §6 observe that local methods from the 8-point start fail this
way, which motivates their certificate).

Pure numpy, no ROS; O(1) in the number of correspondences (works on the 9x9 C_E only).
"""
from __future__ import annotations

import numpy as np

from relpose_ros import linalg
from relpose_ros.geometry.canonical import E0, J0
from relpose_ros.geometry.essential import W
from relpose_ros.geometry.so3 import GENERATORS, exp_so3_batch

__all__ = ["essential_starts", "null_space_candidates", "frames_from_essentials", "batch_lm"]

_GENF = GENERATORS.reshape(3, 9)
_I5 = np.eye(5)
_E0J0 = np.concatenate([E0[:, None], J0], axis=1)


def _fibonacci_half_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = i / n
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    s = np.sqrt(1.0 - z * z)
    return np.stack([z[::-1], s[::-1] * np.cos(phi), s[::-1] * np.sin(phi)], axis=1)  # near v1 first


def null_space_candidates(CE: np.ndarray, n: int = 64, dim: int = 3) -> np.ndarray:
    """(n, 3, 3) matrices E = unvec(V c): unit c on a half-sphere, V the `dim` smallest eigenvectors
    of C_E (dim 3 only; the first candidate is close to the linear estimate V[:, 0])."""
    if dim != 3:
        raise ValueError("only dim=3 is implemented")
    _, V = np.linalg.eigh(CE)
    c = _fibonacci_half_sphere(n)
    return (c @ V[:, :3].T).reshape(n, 3, 3).transpose(0, 2, 1)  # column-major unvec


def frames_from_essentials(Es: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical frames (U, V) of the projections of Es onto the essential manifold: R = U V^T,
    t = U e3, [t]x R = -(U diag(1, 1, 0) V_E^T) for the SVD U diag(s) V_E^T of E (one of the 4
    decompositions; the others have the same cost, seed eq. 21)."""
    U, _, Vt = np.linalg.svd(Es)
    U = U * np.sign(np.linalg.det(U))[:, None, None]
    Vt = Vt * np.sign(np.linalg.det(Vt))[:, None, None]
    return U, np.swapaxes(Vt, 1, 2) @ W.T  # R = U W V_E^T = U V^T


def _costs(CE: np.ndarray, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """e^T C_E e for e = vec(U [e3]x V^T) = vec([t]x R)."""
    e = (V @ (GENERATORS[2].T @ np.swapaxes(U, 1, 2))).reshape(U.shape[0], 9)  # rows of E^T = vec(E)
    return np.einsum("ki,ki->k", e @ CE, e)


def batch_lm(CE: np.ndarray, U: np.ndarray, V: np.ndarray, iters: int, mu0: float = 1e-6):
    """`iters` Levenberg-Marquardt (Gauss-Newton + diagonal damping) steps on e^T C_E e for K starts
    at once, in canonical frames (e = kron(V, U) vec([e3]x)). Returns (U, V, costs)."""
    K = U.shape[0]
    mu = np.full(K, mu0)
    I3 = np.eye(3)
    zero = np.zeros(K)
    f = None
    for _ in range(iters):
        X = (V[:, :, None, :, None] * U[:, None, :, None, :]).reshape(K, 9, 9) @ _E0J0  # (K, 9, 6)
        G = np.swapaxes(X, 1, 2) @ (CE @ X)  # [f, g^T; g, H_gn] in each canonical frame
        f, g, H = G[:, 0, 0], G[:, 1:, 0], G[:, 1:, 1:]
        D = mu[:, None] * (np.diagonal(H, axis1=1, axis2=2) + 1e-12)
        st = -np.linalg.solve(H + D[:, :, None] * _I5, g[:, :, None])[:, :, 0]
        Ew = exp_so3_batch(st[:, :3])  # exp(omega)
        d0, d1 = st[:, 3], st[:, 4]
        c = 1.0 / np.sqrt(1.0 + d0 * d0 + d1 * d1)  # n = normalize(e3 + delta)
        kx = (np.stack([-d1 * c, d0 * c, zero], axis=1) @ _GENF).reshape(K, 3, 3)  # [e3 x n]x
        Rn = I3 + kx + (kx @ kx) / (1.0 + c)[:, None, None]  # rotation taking e3 to n
        Un, Vn = U @ Rn, V @ np.swapaxes(Ew, 1, 2) @ Rn
        fn = _costs(CE, Un, Vn)
        acc = (fn <= f)[:, None, None]
        U, V = np.where(acc, Un, U), np.where(acc, Vn, V)
        mu = np.where(acc[:, 0, 0], np.maximum(mu * 0.1, 1e-12), mu * 10.0)
        f = np.where(acc[:, 0, 0], fn, f)
    return U, V, (f if iters > 0 else _costs(CE, U, V))


def essential_starts(CE: np.ndarray, n: int = 64, schedule=((2, 8), (2, 2))
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Local starts (R, t) for refine_lm_essential, best first.

    n candidates from null_space_candidates, then for each (iters, keep) in schedule: `iters`
    batched LM steps on all survivors, keep the `keep` lowest-cost ones. Default: 64 candidates,
    2 steps, best 8, 2 more steps, best 2 returned (how often refine_lm_essential from starts[0]
    reaches the SDP's certified optimum: experiments/fast_starts.py, docs/bench_fast.md). Survivors are pre-descended
    points, not converged ones: refine them with the full local solver. C_E in any scale.

    Intended use (certificate.essential16.pipeline.solve_fast): the linear start first; only if its certificate fails,
    solve_fast(CE, starts=essential_starts(CE)) (starts[1] is tried only if starts[0] fails).
    """
    CE = np.asarray(CE, float)
    CEs = CE * linalg.trace_scale(CE)
    U, V = frames_from_essentials(null_space_candidates(CEs, n))
    f = None
    for iters, keep in schedule:
        U, V, f = batch_lm(CEs, U, V, iters)
        o = np.argsort(f, kind="stable")[:keep]
        U, V, f = U[o], V[o], f[o]
    if f is None:
        o = np.argsort(_costs(CEs, U, V), kind="stable")
        U, V = U[o], V[o]
    return [(Uk @ Vk.T, Uk[:, 2].copy()) for Uk, Vk in zip(U, V)]
