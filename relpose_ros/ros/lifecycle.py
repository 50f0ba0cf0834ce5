"""main() of a node: rclpy init, spin until SIGINT/SIGTERM, the node's own bounded shutdown."""
from __future__ import annotations

import signal
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def spin_until_stopped(node: Node, stop: threading.Event) -> None:
    """Spin one node on its own executor until stop is set or its context shuts down."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)


def run_node(make_node, prog: str, args=None) -> int:
    """Init, make_node(), spin until SIGINT/SIGTERM, destroy_node(), shut down. Exit code 0, or 1
    with one line on stderr when the node cannot start (bad arguments or parameter overrides)."""
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    node, code = None, 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = make_node()
        spin_until_stopped(node, stop)
    except Exception as exc:  # noqa: BLE001 - bad arguments or parameter overrides: one line, exit 1
        print(f"{prog}: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
