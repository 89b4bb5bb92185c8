"""A small rclpy client that commands θi on ``input_angle`` (used by ``step``, ``steps``, demo).

It waits for the plant's subscription to match before publishing (DDS discovery can take
seconds), publishes reliably, and waits for the acknowledgement before it returns, so a short
command-line run never loses its command.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import time

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

__all__ = ['Commander', 'NoSubscriber', 'topic_in']

COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class NoSubscriber(Exception):
    """Nobody subscribed to the input topic within the timeout."""


def topic_in(namespace: str, name: str) -> str:
    """``name`` under ``namespace`` ('' or '/' for the root)."""
    namespace = namespace.strip()
    if not namespace or namespace == '/':
        return f'/{name}'
    return f'/{namespace.strip("/")}/{name}'


class Commander:
    """Publisher of θi in its own rclpy context (``with Commander(...) as c: c.send(1.0)``).

    Args:
        namespace: the plant's namespace ('' for the root).
        use_sim_time: follow /clock for ``steps`` timing.
        args: ROS arguments for the context.
    """

    def __init__(self, namespace: str = '', *, use_sim_time: bool = False,
                 args: Sequence[str] | None = None, domain_id: int | None = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, args=list(args) if args else None,
                   domain_id=domain_id)
        try:  # (bad --ros-args fail in init above, a bad namespace here)
            self.node = Node('servo_commander', context=self.context,
                             parameter_overrides=[rclpy.parameter.Parameter(
                                 'use_sim_time', value=use_sim_time)],
                             start_parameter_services=False)
            self.topic = topic_in(namespace, 'input_angle')
            self.publisher = self.node.create_publisher(Float64, self.topic, COMMAND_QOS)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> Commander:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.context.ok():
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.shutdown(context=self.context)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks (e.g. /clock) for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))

    def wait_for_subscriber(self, timeout: float, count: int = 1,
                            alive: Callable[[], bool] | None = None) -> None:
        """Block until ``input_angle`` has ``count`` subscribers; NoSubscriber after
        ``timeout`` s, or at once when ``alive()`` (the nodes we started) turns False."""
        end = time.monotonic() + timeout
        while self.publisher.get_subscription_count() < count:
            if alive is not None and not alive():
                raise NoSubscriber(f'a node exited before subscribing to {self.topic}')
            if time.monotonic() >= end:
                raise NoSubscriber(
                    f'no subscriber on {self.topic} after {timeout:g} s: is the plant running '
                    '(servo-backlash plant / ros2 run servo_backlash plant_node) in this '
                    'ROS_DOMAIN_ID and namespace?')
            self.spin_for(0.05)

    def send(self, value: float) -> None:
        """Publish θi = ``value`` [rad] (reliable; see ``wait_acknowledged``)."""
        self.publisher.publish(Float64(data=float(value)))

    def wait_acknowledged(self, timeout: float = 5.0) -> bool:
        """True once every subscriber acknowledged everything sent (DDS heartbeats make this
        take up to a few seconds)."""
        return bool(self.publisher.wait_for_all_acked(Duration(seconds=timeout)))

    def now(self) -> float:
        """The node clock's time [s] (sim time with use_sim_time)."""
        return float(self.node.get_clock().now().nanoseconds) * 1e-9

    def wait_until(self, clock_time: float, timeout: float) -> None:
        """Spin until the node clock reaches ``clock_time`` [s]; TimeoutError after
        ``timeout`` s of wall time."""
        end = time.monotonic() + timeout
        while self.now() < clock_time:
            if time.monotonic() >= end:
                raise TimeoutError(
                    f'the clock did not reach {clock_time:.3f} s within {timeout:g} s')
            self.spin_for(0.01)
