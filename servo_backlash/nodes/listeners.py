"""The plant's ``input_subscribers``: who listens to its commands, as its ROS graph shows it.

Every ``LISTENERS_S`` of steady time the plant reads which nodes subscribe to its resolved
command topic and publishes that set on the latched ``input_subscribers`` when it changes
(layout: docs/ros-interface.md#plant_node), so a commander never misses a recorder the plant
has long discovered.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from servo_backlash.nodes import messages

__all__ = ['LISTENERS_FULL', 'LISTENERS_S', 'Listeners']

LISTENERS_S = 0.2  # period [s of steady time] of the input_subscribers check
LISTENERS_FULL = 5  # every this many checks the names are read even if the count is the same
# The graph's name of an endpoint whose node is not known yet (rmw: discovered before the
# participant's node information; it gets its name within milliseconds, or never for a
# non-ROS DDS reader): not listed, as nobody can wait for it by name.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


class Listeners:
    """Publishes the subscribers of ``topic`` (resolved) on ``input_subscribers`` (``qos``),
    checked now and every ``LISTENERS_S`` of steady time."""

    def __init__(self, node: Node, topic: str, qos: QoSProfile) -> None:
        self._node, self._topic = node, topic
        self._fqn = node.get_fully_qualified_name()
        self._publisher = node.create_publisher(DiagnosticStatus, 'input_subscribers', qos)
        self._listeners: dict[str, int] | None = None  # as last published
        self._count = -1  # subscriptions in the graph at the last full read
        self._checks = 0
        self._unnamed = False  # the last full read met an endpoint without a node name
        self.check()
        node.create_timer(LISTENERS_S, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> None:
        """The names are read (costly: their QoS objects are built in Python) only when the
        count (cheap) changed, when an endpoint had no name yet, and every
        ``LISTENERS_FULL``-th time (a node replaced by another within one period)."""
        self._checks += 1
        node, topic = self._node, self._topic
        count = node.count_subscribers(topic)
        if count == self._count and not self._unnamed and self._checks % LISTENERS_FULL:
            return
        self._count = count
        counts: dict[str, int] = {}
        self._unnamed = False
        for info in node.get_subscriptions_info_by_topic(topic):
            if info.node_name == _UNKNOWN_NODE:  # its participant's node names not yet seen
                self._unnamed = True
                continue
            name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            counts[name] = counts.get(name, 0) + 1
        if counts != self._listeners:
            self._listeners = counts
            self._publisher.publish(messages.subscribers_status(topic, self._fqn, counts))
