"""The numba cache of relpose_ros/compiled/ is keyed on all of its modules, not each kernel's own
file: kernels inline helpers from sibling files, whose edits must invalidate them."""
import importlib
import pkgutil
import shutil

import numba.core.registry

import relpose_ros.compiled as compiled
from relpose_ros.compiled import jit


def _dispatchers():
    for info in pkgutil.iter_modules(compiled.__path__):
        mod = importlib.import_module(f"relpose_ros.compiled.{info.name}")
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == mod.__name__:
                yield obj


def test_every_kernel_uses_the_package_stamp():
    kernels = list(_dispatchers())
    assert len(kernels) > 20
    for d in kernels:
        locator = d._cache._impl._locator
        assert isinstance(locator, (jit.UserProvidedLocator, jit.InTreeLocator, jit.UserWideLocator)), d.__name__
        assert locator.get_source_stamp() == jit.source_stamp()


def test_stamp_changes_with_any_module_of_the_directory(tmp_path):
    for path in (tmp_path / "a", tmp_path / "b"):
        shutil.copytree(jit.HERE, path, ignore=shutil.ignore_patterns("__pycache__"))
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    assert jit.source_stamp(a) == jit.source_stamp(b)  # content, not paths or times
    with open(tmp_path / "b" / "pairs.py", "a") as fh:  # an inlined helper's file, not the kernel's
        fh.write("\n# edited\n")
    assert jit.source_stamp(a) != jit.source_stamp(b)


def test_kernels_outside_the_directory_keep_numba_locators(tmp_path):
    assert jit.InTreeLocator.from_function(test_kernels_outside_the_directory_keep_numba_locators, __file__) is None
