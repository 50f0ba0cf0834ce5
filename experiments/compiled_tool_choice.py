"""Why numba for the compiled hot path: the same C_E kernel (the O(N) pass) as numba (nopython,
nogil, cached) and as C++ (g++ -O3, called through ctypes, the cheapest binding there is), and the
per-call overhead of each on an empty kernel, side by side in one run. Also: the cost of one
16x16 symmetric eigenvalue problem from numba (LAPACK dsyevd through scipy) and from scipy.

    .venv/bin/python experiments/compiled_tool_choice.py
"""
from __future__ import annotations

import ctypes
import pathlib
import subprocess
import tempfile
import time

import numpy as np
from scipy.linalg import lapack

from relpose_ros import single_threaded_blas
from relpose_ros.compiled.data import essential_data_matrix
from relpose_ros.compiled.jit import kernel

CPP = r"""
extern "C" void essential_data_matrix(const double* f1, const double* f2, const double* w, long n,
                                      double* C) {
  for (int p = 0; p < 81; ++p) C[p] = 0.0;
  double a[9];
  for (long i = 0; i < n; ++i) {
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) a[3 * j + k] = f2[3 * i + j] * f1[3 * i + k];
    for (int p = 0; p < 9; ++p) {
      const double wp = w[i] * a[p];
      for (int q = p; q < 9; ++q) C[9 * p + q] += wp * a[q];
    }
  }
  for (int p = 0; p < 9; ++p)
    for (int q = 0; q < p; ++q) C[9 * p + q] = C[9 * q + p];
}
extern "C" void empty(const double* x) {}
"""


@kernel
def _empty(x):
    return 0


@kernel
def _eig16(S):
    return np.linalg.eigvalsh(S)


def _median_us(fn, reps=3000):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def main() -> None:
    single_threaded_blas()
    tmp = pathlib.Path(tempfile.mkdtemp())
    (tmp / "k.cpp").write_text(CPP)
    subprocess.run(["g++", "-O3", "-march=native", "-shared", "-fPIC", "-o", str(tmp / "k.so"),
                    str(tmp / "k.cpp")], check=True)
    lib = ctypes.CDLL(str(tmp / "k.so"))
    dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    lib.essential_data_matrix.argtypes = [dp, dp, dp, ctypes.c_long, dp]
    lib.empty.argtypes = [dp]
    rng = np.random.default_rng(0)
    print("| what | numba [us] | C++ via ctypes [us] |\n|---|---|---|")
    x = np.zeros(3)
    print(f"| empty call, one array argument | {_median_us(lambda: _empty(x)):.2f} | "
          f"{_median_us(lambda: lib.empty(x)):.2f} |")
    for n in (100, 10_000):
        f1, f2 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
        w = np.ones(n)
        out = np.empty((9, 9))

        def cpp(f1=f1, f2=f2, w=w, n=n, out=out):
            lib.essential_data_matrix(f1, f2, w, n, out)
            return out

        assert np.allclose(cpp(), essential_data_matrix(f1, f2, w), rtol=1e-12, atol=1e-12)
        print(f"| C_E, N = {n} | {_median_us(lambda f1=f1, f2=f2, w=w: essential_data_matrix(f1, f2, w)):.2f} | "
              f"{_median_us(cpp):.2f} |")
    S = rng.normal(size=(16, 16))
    S = S + S.T
    print(f"| eigenvalues of a 16x16 symmetric matrix (dsyevd) | {_median_us(lambda: _eig16(S)):.2f} | "
          f"scipy.linalg.lapack.dsyevd: {_median_us(lambda: lapack.dsyevd(S, compute_v=0)):.2f} |")


if __name__ == "__main__":
    main()
