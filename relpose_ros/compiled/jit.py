"""The one numba decorator of the package: nopython, GIL released, on-disk cache."""
from __future__ import annotations

import numba

kernel = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
