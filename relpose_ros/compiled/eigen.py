"""Symmetric eigendecomposition of the kernels' small matrices (9x9) without a LAPACK call.

At n = 9 a LAPACK eigh spends most of its time in the call tree of its level-2 BLAS calls, not in
arithmetic; the same two classic stages written as loops are several times cheaper: Householder
reduction to tridiagonal form with the transformations accumulated, then the implicit QL method
with Wilkinson shifts (EISPACK tred2 / tql2, Wilkinson & Reinsch, Handbook for Automatic
Computation II, 1971). Both are backward stable, like LAPACK's dsyevd. Used where only a start or
a degeneracy statistic depends on the result (the linear start, the homography DLT); the
certificate's eigenvalues stay with LAPACK.
"""
from __future__ import annotations

import math

import numpy as np

from relpose_ros.compiled.jit import kernel

_EPS = 2.0 ** -52
MAX_SWEEPS = 30  # QL iterations per eigenvalue; tql2 needs ~2 (cubic convergence)


@kernel
def _tridiagonalize(V, d, e):
    """tred2: V (the symmetric matrix, lower triangle read) becomes the orthogonal Q of A = Q T Q^T,
    d, e the diagonal and subdiagonal (e[i] couples i - 1 and i) of T."""
    n = V.shape[0]
    for j in range(n):
        d[j] = V[n - 1, j]
    for i in range(n - 1, 0, -1):
        scale = 0.0
        h = 0.0
        for k in range(i):
            scale += abs(d[k])
        if scale == 0.0:
            e[i] = d[i - 1]
            for j in range(i):
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
                V[j, i] = 0.0
        else:
            for k in range(i):
                d[k] /= scale
                h += d[k] * d[k]
            f = d[i - 1]
            g = math.sqrt(h)
            if f > 0:
                g = -g
            e[i] = scale * g
            h -= f * g
            d[i - 1] = f - g
            for j in range(i):
                e[j] = 0.0
            for j in range(i):
                f = d[j]
                V[j, i] = f
                g = e[j] + V[j, j] * f
                for k in range(j + 1, i):
                    g += V[k, j] * d[k]
                    e[k] += V[k, j] * f
                e[j] = g
            f = 0.0
            for j in range(i):
                e[j] /= h
                f += e[j] * d[j]
            hh = f / (h + h)
            for j in range(i):
                e[j] -= hh * d[j]
            for j in range(i):
                f = d[j]
                g = e[j]
                for k in range(j, i):
                    V[k, j] -= f * e[k] + g * d[k]
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
        d[i] = h
    for i in range(n - 1):  # accumulate the transformations
        V[n - 1, i] = V[i, i]
        V[i, i] = 1.0
        h = d[i + 1]
        if h != 0.0:
            for k in range(i + 1):
                d[k] = V[k, i + 1] / h
            for j in range(i + 1):
                g = 0.0
                for k in range(i + 1):
                    g += V[k, i + 1] * V[k, j]
                for k in range(i + 1):
                    V[k, j] -= g * d[k]
        for k in range(i + 1):
            V[k, i + 1] = 0.0
    for j in range(n):
        d[j] = V[n - 1, j]
        V[n - 1, j] = 0.0
    V[n - 1, n - 1] = 1.0
    e[0] = 0.0


@kernel
def _ql(V, d, e):
    """tql2: the eigenvalues of the tridiagonal (d, e) into d, its rotations applied to V's columns;
    False when an eigenvalue did not converge in MAX_SWEEPS iterations."""
    n = d.shape[0]
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0
    f = 0.0
    tst1 = 0.0
    for lo in range(n):
        tst1 = max(tst1, abs(d[lo]) + abs(e[lo]))
        m = lo
        while m < n - 1 and not abs(e[m]) <= _EPS * tst1:
            m += 1
        if m > lo:
            it = 0
            while True:
                it += 1
                if it > MAX_SWEEPS:
                    return False
                g = d[lo]
                p = (d[lo + 1] - g) / (2.0 * e[lo])
                r = math.hypot(p, 1.0)
                if p < 0:
                    r = -r
                d[lo] = e[lo] / (p + r)
                d[lo + 1] = e[lo] * (p + r)
                dl1 = d[lo + 1]
                h = g - d[lo]
                for i in range(lo + 2, n):
                    d[i] -= h
                f += h
                p = d[m]
                c = 1.0
                c2 = c
                c3 = c
                el1 = e[lo + 1]
                s = 0.0
                s2 = 0.0
                for i in range(m - 1, lo - 1, -1):
                    c3 = c2
                    c2 = c
                    s2 = s
                    g = c * e[i]
                    h = c * p
                    r = math.hypot(p, e[i])
                    e[i + 1] = s * r
                    s = e[i] / r
                    c = p / r
                    p = c * d[i] - s * g
                    d[i + 1] = h + s * (c * g + s * d[i])
                    for k in range(n):
                        h = V[k, i + 1]
                        V[k, i + 1] = s * V[k, i] + c * h
                        V[k, i] = c * V[k, i] - s * h
                p = -s * s2 * c3 * el1 * e[lo] / dl1
                e[lo] = s * p
                d[lo] = c * p
                if not abs(e[lo]) > _EPS * tst1:
                    break
        d[lo] = d[lo] + f
        e[lo] = 0.0
    return True


@kernel
def eigh_small(A):
    """(eigenvalues ascending, eigenvectors as columns) of the symmetric A (lower triangle read),
    as np.linalg.eigh up to rounding and the signs of the vectors; all NaN when A is not finite or
    the iteration did not converge."""
    n = A.shape[0]
    V = np.empty((n, n))
    finite = True
    for i in range(n):
        for j in range(n):
            V[i, j] = A[i, j]
            finite = finite and math.isfinite(A[i, j])
    d = np.empty(n)
    e = np.empty(n)
    if finite:
        _tridiagonalize(V, d, e)
        finite = _ql(V, d, e)
    if not finite:
        d[:] = np.nan
        V[:, :] = np.nan
        return d, V
    for i in range(n - 1):  # sort ascending (selection sort, n swaps at most)
        k = i
        p = d[i]
        for j in range(i + 1, n):
            if d[j] < p:
                k = j
                p = d[j]
        if k != i:
            d[k] = d[i]
            d[i] = p
            for r in range(n):
                tmp = V[r, i]
                V[r, i] = V[r, k]
                V[r, k] = tmp
    return d, V
