"""What every node shares: parameter descriptors, QoS profiles, the Jazzy ``main()`` shape."""

from __future__ import annotations

import signal
import sys
import threading
import traceback
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

# Topic QoS (README "Topics and QoS"). Publishers are reliable/volatile: `ros2 bag record` and
# best-effort or reliable subscribers all match. Control-stream subscribers are best effort with a
# short queue: the newest sample is the only one that matters, and they match any publisher.
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
CONTROL_SUBSCRIPTION_QOS = QoSProfile(
    depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST
)


def describe(
    description: str,
    *,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
    read_only: bool = False,
) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]))]
    if int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]))]
    return descriptor


def declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
    return node.declare_parameter(name, default, descriptor).value


def run_node(factory: Callable[[], Node], args: list[str] | None = None, on_exit: Callable[[Node], None] | None = None) -> int:
    """The Jazzy ``main()`` shape: init, spin, catch Ctrl-C and external shutdown, and always run
    ``on_exit`` (command zero) and destroy the node.

    SIGINT and SIGTERM only set a flag that the spin loop checks between bounded ``spin_once``
    calls (at most 50 ms apart). Neither rclpy's handler (it shuts the context down mid-spin, and
    ``on_exit`` needs a live context to publish zeros) nor an exception raised from a Python
    handler (it can land inside a pybind call in the executor and surface as a RuntimeError) is
    used.
    """
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set()) for signum in (signal.SIGINT, signal.SIGTERM)}
    node = None
    status = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - logged, zero commanded in finally, non-zero exit
        traceback.print_exc()
        status = 1
    finally:
        try:
            if node is not None:
                if on_exit is not None:
                    on_exit(node)
                node.destroy_node()
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            rclpy.try_shutdown()
    return status
