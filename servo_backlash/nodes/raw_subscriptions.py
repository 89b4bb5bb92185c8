"""The analysis node's subscriptions: one raw (serialised) subscription per topic.

Every message is handed over as received, to be recorded as it came and decoded only where the
analysis needs it. A subscription that cannot match a publisher (a best-effort ``joint_states``,
a volatile writer of a latched topic) is made again with what that publisher offers.
"""

from __future__ import annotations

from collections.abc import Callable
import functools
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from servo_backlash.nodes.interface import HISTORY_QOS, RELIABLE_DEEP

__all__ = ['RawSubscriptions', 'qos_for', 'type_name']

RESUBSCRIBE_S = 0.1  # period [s of steady time] of the incompatible-QoS check


def qos_for(topic: str) -> QoSProfile:
    """The QoS this package gives ``topic`` (by its last name): with the plant's history
    (``interface.HISTORY_QOS``: events, plant_description, predictions), else reliable and
    volatile (the latched input_subscribers too: a recorder has always read it volatile)."""
    return HISTORY_QOS.get(topic.rsplit('/', 1)[-1], RELIABLE_DEEP)


def type_name(msg_class: Any) -> str:
    """'pkg/msg/Name' of a message class."""
    module = msg_class.__module__.split('.')[0]
    return f'{module}/msg/{msg_class.__name__}'


def _message_class(msgtype: str) -> Any:
    package, _, name = msgtype.split('/')
    module = __import__(f'{package}.msg', fromlist=[name])
    return getattr(module, name)


class RawSubscriptions:
    """Raw subscriptions of ``node``; ``callback(topic, data)`` gets every message."""

    def __init__(self, node: Node, callback: Callable[[str, bytes], None]) -> None:
        self._node, self._callback = node, callback
        self._types: dict[str, str] = {}  # topic -> message type
        self._subscriptions: dict[str, Any] = {}  # topic -> its raw subscription
        self._incompatible: set[str] = set()  # topics to subscribe to again, compatibly
        node.create_timer(RESUBSCRIBE_S, self._resubscribe_incompatible,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def type_of(self, topic: str) -> str | None:
        """The message type ``topic`` is subscribed with, or None."""
        return self._types.get(topic)

    def subscribe(self, topic: str, msgtype: str) -> None:
        """Subscribe to ``topic`` (resolved) once, with ``qos_for`` it made compatible."""
        if topic in self._types:
            return
        self._types[topic] = msgtype
        self._create(topic, msgtype, self._compatible(topic, qos_for(topic)))

    def _create(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        callbacks = SubscriptionEventCallbacks(
            incompatible_qos=functools.partial(self._on_incompatible, topic))
        self._subscriptions[topic] = self._node.create_subscription(
            _message_class(msgtype), topic, functools.partial(self._callback, topic), qos,
            raw=True, event_callbacks=callbacks)

    def _compatible(self, topic: str, qos: QoSProfile) -> QoSProfile:
        """``qos`` relaxed to what the topic's known publishers offer: best effort if one
        of them is best effort (e.g. joint_states_qos:=sensor_data), volatile if one of them
        is volatile. A best-effort reader matches reliable writers too."""
        offered = self._node.get_publishers_info_by_topic(topic)
        reliability, durability = qos.reliability, qos.durability
        if any(info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
               for info in offered):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if any(info.qos_profile.durability == DurabilityPolicy.VOLATILE for info in offered):
            durability = DurabilityPolicy.VOLATILE
        if (reliability, durability) == (qos.reliability, qos.durability):
            return qos
        return QoSProfile(depth=qos.depth, reliability=reliability, durability=durability)

    def _on_incompatible(self, topic: str, info: QoSRequestedIncompatibleQoSInfo) -> None:
        """A publisher our reader cannot match (say, best effort): subscribe again (see
        ``_resubscribe_incompatible``; not from inside the subscription's own callback)."""
        del info
        self._incompatible.add(topic)

    def _resubscribe_incompatible(self) -> None:
        """Replace the subscriptions that met an incompatible publisher by compatible ones
        (``_compatible``), logging the change once per topic."""
        while self._incompatible:
            topic = self._incompatible.pop()
            old = self._subscriptions.get(topic)
            if old is None:
                continue
            qos = self._compatible(topic, old.qos_profile)
            if (qos.reliability, qos.durability) == (
                    old.qos_profile.reliability, old.qos_profile.durability):
                continue  # the publisher left again, or a mismatch this node cannot relax
            self._node.destroy_subscription(old)
            self._create(topic, self._types[topic], qos)
            self._node.get_logger().info(
                f'{topic}: subscribed {qos.reliability.name.lower()}, '
                f'{qos.durability.name.lower()} (what its publisher offers)')
