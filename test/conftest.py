"""Test layers: unit (fast, pure functions), integration (real rclpy + DDS, bags, colcon, real
data), statistical (seeded sweeps over many instances). Each test gets the marker of its folder:

    bash scripts/test.sh test/unit          # or: .venv/bin/python -m pytest -m unit
    bash scripts/test.sh -m "not statistical"
"""
import pathlib

import pytest

from relpose_ros import single_threaded_blas

LAYERS = ("unit", "integration", "statistical")

single_threaded_blas()  # as the node, tools and benchmarks do


def pytest_collection_modifyitems(config, items):
    for item in items:
        parts = pathlib.Path(str(item.fspath)).parts
        for layer in LAYERS:
            if layer in parts:
                item.add_marker(getattr(pytest.mark, layer))
