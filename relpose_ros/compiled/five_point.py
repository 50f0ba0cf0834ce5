"""The batched 5-point solver of the RANSAC hypotheses (robust.five_point documents the method):
per sample a Householder null space of the 5x9 epipolar system, the 10 cubic constraints,
a 10x10 elimination, the eigenvalues of the 10x10 action matrix (balancing, Hessenberg
reduction, Francis double-shift QR) and, for each real one x, the root's y and z from a 6x5 linear
system the action matrix's structure gives (_root_yz; its eigenvector by inverse iteration when
that system is degenerate)."""
from __future__ import annotations

import itertools
import math

import numpy as np

from relpose_ros.compiled.jit import kernel


def monomial_tables():
    """Monomial orders of the solver: linear (x, y, z, 1), quadratic (x^2, xy, xz, y^2, yz, z^2,
    x, y, z, 1), cubic (the 10 degree-3 monomials, then the quadratic ones). Returns the product
    tables P11 (16, 10) (linear x linear -> quadratic) and P21 (40, 20) (quadratic x linear ->
    cubic) as 0/1 matrices, and the action of multiplication by x on the quadratic basis: pairs
    (k, j) with x b_k = b_j, and pairs (k, i) with x b_k = the eliminated cubic i."""
    lin = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 0)]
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
    unit, red = [], []
    for k, m in enumerate(quad):
        xm = (m[0] + 1, m[1], m[2])
        (unit.append((k, qi[xm])) if xm in qi else red.append((k, ci[xm])))
    return prod(lin, lin, quad), prod(quad, lin, cub), np.array(unit).T, np.array(red).T


P11, P21, ACT_UNIT, ACT_RED = monomial_tables()
_I11 = np.ascontiguousarray(np.argmax(P11, axis=1)).reshape(4, 4)  # a_i b_j -> quadratic monomial
_I21 = np.ascontiguousarray(np.argmax(P21, axis=1)).reshape(10, 4)  # a_i b_j -> cubic monomial


@kernel
def _mul11(a, b, I11, out, sign):
    """out += sign * a b for linear polynomials a, b (4,) -> quadratic (10,)."""
    for i in range(4):
        for j in range(4):
            out[I11[i, j]] += sign * a[i] * b[j]


@kernel
def _mul21(a, b, I21, out, sign):
    """out += sign * a b for a quadratic a (10,) and a linear b (4,) -> cubic (20,)."""
    for i in range(10):
        for j in range(4):
            out[I21[i, j]] += sign * a[i] * b[j]


@kernel
def _null_space(f1, f2):
    """(3, 3, 4): an orthonormal basis of the null space of the 5x9 system Q vec(E) = 0 (rows
    f1_i (x) f2_i, row-major vec), the last 4 columns of the complete Householder QR of Q^T
    (LAPACK's reflector convention)."""
    A = np.empty((9, 5))
    for i in range(5):
        for j in range(3):
            for k in range(3):
                A[3 * j + k, i] = f1[i, j] * f2[i, k]
    V = np.zeros((5, 9))  # reflector k: I - tau_k v_k v_k^T, v_k[k] = 1, zero above k
    tau = np.zeros(5)
    for k in range(5):
        alpha = A[k, k]
        xn = 0.0
        for i in range(k + 1, 9):
            xn += A[i, k] * A[i, k]
        xn = math.sqrt(xn)
        V[k, k] = 1.0
        if xn == 0.0:
            continue
        beta = -math.copysign(math.hypot(alpha, xn), alpha)
        tau[k] = (beta - alpha) / beta
        s = 1.0 / (alpha - beta)
        for i in range(k + 1, 9):
            V[k, i] = A[i, k] * s
        A[k, k] = beta
        for c in range(k + 1, 5):
            d = 0.0
            for i in range(k, 9):
                d += V[k, i] * A[i, c]
            d *= tau[k]
            for i in range(k, 9):
                A[i, c] -= d * V[k, i]
    N = np.zeros((3, 3, 4))
    x = np.empty(9)
    for c in range(4):
        x[:] = 0.0
        x[5 + c] = 1.0
        for k in range(4, -1, -1):  # Q e_{5+c} = H_1 ... H_5 e_{5+c}
            d = 0.0
            for i in range(k, 9):
                d += V[k, i] * x[i]
            d *= tau[k]
            for i in range(k, 9):
                x[i] -= d * V[k, i]
        for p in range(9):
            N[p // 3, p % 3, c] = x[p]
    return N


@kernel
def _constraints(E, I11, I21):
    """(10, 20): det E = 0 and 2 E E^T E - tr(E E^T) E = 0 (row-major) over the cubic monomials."""
    EEt = np.zeros((3, 3, 10))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                _mul11(E[i, k], E[j, k], I11, EEt[i, j], 1.0)
    tr = EEt[0, 0] + EEt[1, 1] + EEt[2, 2]
    A = np.zeros((10, 20))
    cross = np.zeros((3, 10))
    for j in range(3):
        j1, j2 = (j + 1) % 3, (j + 2) % 3
        _mul11(E[1, j1], E[2, j2], I11, cross[j], 1.0)
        _mul11(E[1, j2], E[2, j1], I11, cross[j], -1.0)
        _mul21(cross[j], E[0, j], I21, A[0], 1.0)
    for i in range(3):
        for j in range(3):
            row = A[1 + 3 * i + j]
            for k in range(3):
                _mul21(EEt[i, k], E[k, j], I21, row, 2.0)
            _mul21(tr, E[i, j], I21, row, -1.0)
    return A


@kernel
def _lu_solve(A, B):
    """(A^-1 B, ok) by Gaussian elimination with partial pivoting (in place on copies); ok False
    when a pivot is exactly zero (LAPACK getrf's singularity test)."""
    A = A.copy()
    X = B.copy()
    n, m = A.shape[0], X.shape[1]
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if A[p, k] == 0.0:
            return X, False
        if p != k:
            for c in range(n):
                A[k, c], A[p, c] = A[p, c], A[k, c]
            for c in range(m):
                X[k, c], X[p, c] = X[p, c], X[k, c]
        for i in range(k + 1, n):
            r = A[i, k] / A[k, k]
            if r != 0.0:
                for c in range(k + 1, n):
                    A[i, c] -= r * A[k, c]
                for c in range(m):
                    X[i, c] -= r * X[k, c]
    for k in range(n - 1, -1, -1):
        for c in range(m):
            s = X[k, c]
            for j in range(k + 1, n):
                s -= A[k, j] * X[j, c]
            X[k, c] = s / A[k, k]
    return X, True


@kernel
def _balance(a):
    """Diagonal similarity scaling by powers of 2 that equalizes row and column norms (Parlett and
    Reinsch, as LAPACK gebal without permutations); eigenvalues unchanged."""
    n = a.shape[0]
    done = False
    while not done:
        done = True
        for i in range(n):
            c, r = 0.0, 0.0
            for j in range(n):
                if j != i:
                    c += abs(a[j, i])
                    r += abs(a[i, j])
            if c == 0.0 or r == 0.0:
                continue
            g, f, s = r / 2.0, 1.0, c + r
            while c < g:
                f *= 2.0
                c *= 4.0
            g = r * 2.0
            while c > g:
                f /= 2.0
                c /= 4.0
            if (c + r) / f < 0.95 * s:
                done = False
                for j in range(n):
                    a[i, j] /= f
                for j in range(n):
                    a[j, i] *= f


@kernel
def _hessenberg(a):
    """Reduce a to upper Hessenberg form in place by stabilized elementary similarities
    (Gaussian elimination with pivoting, EISPACK elmhes); entries below the subdiagonal zeroed."""
    n = a.shape[0]
    for m in range(1, n - 1):
        x, piv = 0.0, m
        for j in range(m, n):
            if abs(a[j, m - 1]) > abs(x):
                x, piv = a[j, m - 1], j
        if piv != m:
            for j in range(m - 1, n):
                a[piv, j], a[m, j] = a[m, j], a[piv, j]
            for j in range(n):
                a[j, piv], a[j, m] = a[j, m], a[j, piv]
        if x != 0.0:
            for i in range(m + 1, n):
                y = a[i, m - 1]
                if y != 0.0:
                    y /= x
                    a[i, m - 1] = 0.0
                    for j in range(m, n):
                        a[i, j] -= y * a[m, j]
                    for j in range(n):
                        a[j, m] += y * a[j, i]


@kernel
def _hqr(a, wr, wi):
    """Eigenvalues (wr + i wi) of the upper Hessenberg a (destroyed) by the Francis double-shift
    QR iteration with exceptional shifts (EISPACK hqr); False if an eigenvalue takes > 30 sweeps."""
    n = a.shape[0]
    anorm = 0.0
    for i in range(n):
        for j in range(max(i - 1, 0), n):
            anorm += abs(a[i, j])
    nn, t = n - 1, 0.0
    x = y = z = p = q = r = s = w = 0.0
    while nn >= 0:
        its = 0
        while True:
            lo = nn
            while lo >= 1:
                s = abs(a[lo - 1, lo - 1]) + abs(a[lo, lo])
                if s == 0.0:
                    s = anorm
                if abs(a[lo, lo - 1]) + s == s:
                    a[lo, lo - 1] = 0.0
                    break
                lo -= 1
            x = a[nn, nn]
            if lo == nn:  # one real root
                wr[nn], wi[nn] = x + t, 0.0
                nn -= 1
                break
            y = a[nn - 1, nn - 1]
            w = a[nn, nn - 1] * a[nn - 1, nn]
            if lo == nn - 1:  # a 2x2 block: two real roots or a conjugate pair
                p = 0.5 * (y - x)
                q = p * p + w
                z = math.sqrt(abs(q))
                x += t
                if q >= 0.0:
                    z = p + math.copysign(z, p)
                    wr[nn - 1] = wr[nn] = x + z
                    if z != 0.0:
                        wr[nn] = x - w / z
                    wi[nn - 1] = wi[nn] = 0.0
                else:
                    wr[nn - 1] = wr[nn] = x + p
                    wi[nn - 1], wi[nn] = z, -z
                nn -= 2
                break
            if its == 30:
                return False
            if its == 10 or its == 20:  # exceptional shift
                t += x
                for i in range(nn + 1):
                    a[i, i] -= x
                s = abs(a[nn, nn - 1]) + abs(a[nn - 1, nn - 2])
                x = y = 0.75 * s
                w = -0.4375 * s * s
            its += 1
            m = nn - 2
            while m >= lo:  # two consecutive small subdiagonal elements
                z = a[m, m]
                r = x - z
                s = y - z
                p = (r * s - w) / a[m + 1, m] + a[m, m + 1]
                q = a[m + 1, m + 1] - z - r - s
                r = a[m + 2, m + 1]
                s = abs(p) + abs(q) + abs(r)
                p /= s
                q /= s
                r /= s
                if m == lo:
                    break
                u = abs(a[m, m - 1]) * (abs(q) + abs(r))
                v = abs(p) * (abs(a[m - 1, m - 1]) + abs(z) + abs(a[m + 1, m + 1]))
                if u + v == v:
                    break
                m -= 1
            for i in range(m + 2, nn + 1):
                a[i, i - 2] = 0.0
                if i != m + 2:
                    a[i, i - 3] = 0.0
            for k in range(m, nn):  # double QR step on rows lo..nn, columns m..nn
                if k != m:
                    p = a[k, k - 1]
                    q = a[k + 1, k - 1]
                    r = a[k + 2, k - 1] if k != nn - 1 else 0.0
                    x = abs(p) + abs(q) + abs(r)
                    if x != 0.0:
                        p /= x
                        q /= x
                        r /= x
                s = math.copysign(math.sqrt(p * p + q * q + r * r), p)
                if s == 0.0:
                    continue
                if k == m:
                    if lo != m:
                        a[k, k - 1] = -a[k, k - 1]
                else:
                    a[k, k - 1] = -s * x
                p += s
                x = p / s
                y = q / s
                z = r / s
                q /= p
                r /= p
                for j in range(k, nn + 1):
                    p = a[k, j] + q * a[k + 1, j]
                    if k != nn - 1:
                        p += r * a[k + 2, j]
                        a[k + 2, j] -= p * z
                    a[k + 1, j] -= p * y
                    a[k, j] -= p * x
                for i in range(lo, min(nn, k + 3) + 1):
                    p = x * a[i, k] + y * a[i, k + 1]
                    if k != nn - 1:
                        p += z * a[i, k + 2]
                        a[i, k + 2] -= p * r
                    a[i, k + 1] -= p * q
                    a[i, k] -= p
            if lo >= nn - 1:
                break
    return True


@kernel
def _eigenvector(M, lam, A, perm, v, b):
    """Eigenvector v of M for the real eigenvalue lam by two steps of inverse iteration (LU of
    M - lam I with partial pivoting, a zero pivot replaced by eps |M|); A, perm, b: workspaces."""
    n = M.shape[0]
    nrm = 0.0
    for i in range(n):
        perm[i] = i
        v[i] = 1.0
        for j in range(n):
            A[i, j] = M[i, j]
            nrm = max(nrm, abs(M[i, j]))
        A[i, i] -= lam
    tiny = 2.220446049250313e-16 * max(nrm, 1e-300)
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if p != k:
            for c in range(n):
                A[k, c], A[p, c] = A[p, c], A[k, c]
            perm[k], perm[p] = perm[p], perm[k]
        if abs(A[k, k]) < tiny:
            A[k, k] = tiny
        d = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / d
            A[i, k] = f
            for c in range(k + 1, n):
                A[i, c] -= f * A[k, c]
    for _ in range(2):
        for i in range(n):
            x = v[perm[i]]
            for j in range(i):
                x -= A[i, j] * b[j]
            b[i] = x
        for i in range(n - 1, -1, -1):
            x = b[i]
            for j in range(i + 1, n):
                x -= A[i, j] * b[j]
            b[i] = x / A[i, i]
        s = 0.0
        for i in range(n):
            s += b[i] * b[i]
        s = 1.0 / math.sqrt(s)
        for i in range(n):
            v[i] = b[i] * s


@kernel
def _root_yz(Cr, red, lam, S, yz):
    """(y, z) of the root with x = lam from the action matrix's structure (ok False: use
    _eigenvector): with b = (x^2, xy, xz, y^2, yz, z^2, x, y, z, 1) at the root, the unit rows of M
    give b_6 = lam, b_0 = lam^2, b_1 = lam y, b_2 = lam z (b_9 = 1), and the six eliminated rows
    lam b_k + Cr_i . b = 0 are linear in u = (y^2, yz, z^2, y, z): a consistent 6x5 system, solved by
    elimination with partial pivoting over all six rows (the least pivotal row left out). S: (6, 6)
    workspace."""
    l2 = lam * lam
    for q in range(6):
        k, i = red[0, q], red[1, q]
        S[q, 0] = Cr[i, 3] + (lam if k == 3 else 0.0)
        S[q, 1] = Cr[i, 4] + (lam if k == 4 else 0.0)
        S[q, 2] = Cr[i, 5] + (lam if k == 5 else 0.0)
        S[q, 3] = Cr[i, 1] * lam + Cr[i, 7] + (l2 if k == 1 else 0.0)
        S[q, 4] = Cr[i, 2] * lam + Cr[i, 8] + (l2 if k == 2 else 0.0)
        S[q, 5] = -(Cr[i, 0] * l2 + Cr[i, 6] * lam + Cr[i, 9] + (l2 * lam if k == 0 else 0.0))
    big = 0.0
    for q in range(6):
        for c in range(5):
            big = max(big, abs(S[q, c]))
    tiny = 1e-6 * big  # below, the solve loses accuracy against inverse iteration (measured)
    for c in range(5):
        p = c
        for q in range(c + 1, 6):
            if abs(S[q, c]) > abs(S[p, c]):
                p = q
        if not abs(S[p, c]) > tiny:
            return False
        if p != c:
            for j in range(6):
                S[c, j], S[p, j] = S[p, j], S[c, j]
        for q in range(c + 1, 6):
            r = S[q, c] / S[c, c]
            for j in range(c, 6):
                S[q, j] -= r * S[c, j]
    for c in range(4, 2, -1):  # only y (u_3) and z (u_4) are needed
        x = S[c, 5]
        for j in range(c + 1, 5):
            x -= S[c, j] * yz[j - 3]
        yz[c - 3] = x / S[c, c]
    return True


@kernel
def _sample_roots(f1, f2, I11, I21, unit, red, Es, valid):
    """The real roots of one sample into Es (10, 3, 3) (unit Frobenius norm), valid (10,)."""
    E = _null_space(f1, f2)
    A = _constraints(E, I11, I21)
    Cr, ok = _lu_solve(A[:, :10], A[:, 10:])  # eliminated cubic_i = -Cr_i . b
    M = np.zeros((10, 10))  # action matrix of multiplication by x
    if ok:
        for q in range(unit.shape[1]):
            M[unit[0, q], unit[1, q]] = 1.0
        for q in range(red.shape[1]):
            for c in range(10):
                M[red[0, q], c] = -Cr[red[1, q], c]
        for i in range(10):
            for c in range(10):
                if not np.isfinite(M[i, c]):
                    ok = False
    if not ok:
        return
    H = M.copy()
    _balance(H)
    _hessenberg(H)
    wr, wi = np.zeros(10), np.zeros(10)
    if not _hqr(H, wr, wi):
        return
    perm, v, w = np.empty(10, dtype=np.int64), np.empty(10), np.empty(10)
    S, xyz = np.empty((6, 6)), np.empty(3)
    for p in range(10):
        if abs(wi[p]) > 1e-6 * max(1.0, abs(wr[p])):
            continue
        xyz[0] = wr[p]
        if not _root_yz(Cr, red, wr[p], S, xyz[1:]):
            _eigenvector(M, wr[p], H, perm, v, w)
            for c in range(3):
                xyz[c] = v[6 + c] / v[9]
        s = 0.0
        for i in range(3):
            for j in range(3):
                e = 0.0
                for c in range(3):
                    e += E[i, j, c] * xyz[c]
                e += E[i, j, 3]
                Es[p, i, j] = e
                s += e * e
        s = math.sqrt(s)
        good = True
        for i in range(3):
            for j in range(3):
                Es[p, i, j] /= s
                good &= np.isfinite(Es[p, i, j])
        if good:
            valid[p] = True
        else:
            Es[p] = 0.0


@kernel
def five_point_batch(f1, f2, I11, I21, unit, red):
    """(Es (B, 10, 3, 3), valid (B, 10)) for samples f1, f2 (B, 5, 3) (robust.five_point.five_point_batch);
    I11, I21, unit, red the monomial index tables of this module."""
    B = f1.shape[0]
    Es = np.zeros((B, 10, 3, 3))
    valid = np.zeros((B, 10), dtype=np.bool_)
    for b in range(B):
        _sample_roots(f1[b], f2[b], I11, I21, unit, red, Es[b], valid[b])
    return Es, valid


TABLES = (_I11, _I21, np.ascontiguousarray(ACT_UNIT), np.ascontiguousarray(ACT_RED))
