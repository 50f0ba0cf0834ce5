"""The numba decorators of the package: nopython, GIL released, on-disk cache; `inline` for the
per-pair terms, inlined into the loops that call them (numba IR), so LLVM sees their scalars.

Cache validity: numba keys a cached kernel on the contents of its own source file only, but the
kernels here inline helpers from sibling files (pairs.py, dense.py, ...), so an edit there would
leave stale machine code in the cache. The locators below, registered ahead of numba's own, give
every kernel of this directory (wherever numba would put its cache: NUMBA_CACHE_DIR, the
in-tree __pycache__, the user-wide directory) one source stamp: the hash of all its modules. Any edit in
relpose_ros/compiled/ invalidates the whole cache (one recompilation, as on a fresh install).
"""
from __future__ import annotations

import functools
import hashlib
import os

import numba
from numba.core import caching

HERE = os.path.dirname(os.path.abspath(__file__))


@functools.cache
def _stamp(directory: str, listing: tuple) -> str:
    digest = hashlib.sha256()
    for name, _mtime, _size in listing:
        with open(os.path.join(directory, name), "rb") as fh:
            digest.update(name.encode() + b"\0" + fh.read() + b"\0")
    return digest.hexdigest()


def source_stamp(directory: str = HERE) -> str:
    """sha256 over the names and contents of the .py modules of directory (memoized on their
    mtimes and sizes, so an edit during the process is seen)."""
    names = sorted(n for n in os.listdir(directory) if n.endswith(".py"))
    stats = [os.stat(os.path.join(directory, n)) for n in names]
    return _stamp(directory, tuple((n, st.st_mtime_ns, st.st_size) for n, st in zip(names, stats)))


class _PackageStamp:
    """Locator mixin: claims only kernels defined in this directory; their stamp is the package's."""

    def get_source_stamp(self):
        return source_stamp()

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.dirname(os.path.abspath(py_file)) != HERE:
            return None
        return super().from_function(py_func, py_file)


class UserProvidedLocator(_PackageStamp, caching.UserProvidedCacheLocator):
    """NUMBA_CACHE_DIR when set."""


class InTreeLocator(_PackageStamp, caching.InTreeCacheLocator):
    """compiled/__pycache__ when writable."""


class UserWideLocator(_PackageStamp, caching.UserWideCacheLocator):
    """The user-wide numba cache directory otherwise (read-only installs)."""


for _i, _cls in enumerate((UserProvidedLocator, InTreeLocator, UserWideLocator)):
    if _cls not in caching.CacheImpl._locator_classes:
        caching.CacheImpl._locator_classes.insert(_i, _cls)

kernel = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

inline = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
