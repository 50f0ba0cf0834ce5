"""The numba decorators of the package: nopython, GIL released, on-disk cache; `inline` for the
per-pair terms, inlined into the loops that call them (numba IR), so LLVM sees their scalars."""
from __future__ import annotations

import numba

kernel = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

inline = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
