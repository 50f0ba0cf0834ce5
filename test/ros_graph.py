"""Scaffolding of the launchless ROS tests: one rclpy Context with its executor, polled waits."""
from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class ContextGraph:
    """rclpy.init on its own Context and domain; subclasses add nodes with add()."""

    spin_step = 0.05

    def __init__(self, domain_id: int):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=self.spin_step)
        return bool(cond())

    def close(self) -> None:
        for n in self.nodes:
            n.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.ctx)


def graph_fixture(cls):
    """A pytest fixture making cls(...) graphs on demand and closing them all afterwards."""

    @pytest.fixture
    def factory():
        made = []

        def make(*args, **kw):
            made.append(cls(*args, **kw))
            return made[-1]

        yield make
        for g in made:
            g.close()

    return factory
