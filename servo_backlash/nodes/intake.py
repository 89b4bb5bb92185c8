"""Command intake: messages of a command topic taken in batches by the plant's ticks.

An executor takes and dispatches every message on its own, so a 10 kHz burst of commands would
eat much of a core and queue the ticks behind it. ``CommandIntake`` keeps its subscription (of
the node: names, remapping and the graph as usual) out of the executor, and each tick takes
everything received so far, each message with the instant the middleware received it
(``received_timestamp``, system clock), so an input takes effect when it arrived
(docs/performance.md: the plant command intake). It uses rclpy's binding
(``rclpy_implementation``), as rclpy's own executors do; without it, a raw subscription queues
the messages with the system time of the callback (correct, only slower).
"""

from __future__ import annotations

from collections import deque
import math
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

__all__ = ['CommandIntake']


def _bind_subscription(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Any:
    """An rcl subscription of ``node`` that no executor knows about (rclpy's binding)."""
    check_is_valid_msg_type(msg_type)  # also loads the type support the binding needs
    from rclpy.impl.implementation_singleton import rclpy_implementation
    with node.handle:
        return rclpy_implementation.Subscription(
            node.handle, msg_type, topic, qos.get_c_qos_profile())


class CommandIntake:
    """Serialised messages of ``msg_type`` on ``topic`` (a subscription of ``node``), taken
    in arrival order with their arrival instants."""

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> None:
        self._node = node
        self._msg_type = msg_type
        self._handle: Any = None
        self._queue: deque[tuple[bytes, int]] = deque()
        self._subscription: Any = None
        try:
            self._handle = _bind_subscription(node, msg_type, topic, qos)
        except (ImportError, AttributeError, TypeError, ValueError):
            # ValueError: a bad topic name; create_subscription then says what is wrong.
            self._subscription = node.create_subscription(
                msg_type, topic, self._queue_message, qos, raw=True)

    @property
    def batched(self) -> bool:
        """True when messages wait in the middleware until taken (no executor dispatch)."""
        return self._handle is not None

    @property
    def topic(self) -> str:
        """The fully resolved topic name."""
        handle = self._live_handle()
        with handle:
            return str(handle.get_topic_name())

    def publisher_count(self) -> int:
        handle = self._live_handle()
        with handle:
            return int(handle.get_publisher_count())

    def _live_handle(self) -> Any:
        if self._handle is not None:
            return self._handle
        if self._subscription is not None:
            return self._subscription.handle
        raise RuntimeError('the command intake is destroyed')

    def _queue_message(self, data: bytes) -> None:
        self._queue.append((data, time.time_ns()))

    def take(self, max_count: int | None = None) -> list[tuple[bytes, int]]:
        """The messages received so far (at most ``max_count``), oldest first: (serialised
        bytes, arrival instant [ns since the epoch, system clock; 0 if the middleware gave
        none])."""
        limit = math.inf if max_count is None else max_count
        out: list[tuple[bytes, int]] = []
        if self._handle is None:
            queue = self._queue
            while queue and len(out) < limit:
                out.append(queue.popleft())
            return out
        handle, msg_type = self._handle, self._msg_type
        with handle:
            while len(out) < limit:
                result = handle.take_message(msg_type, True)
                if result is None:
                    break
                data, info = result
                out.append((data, int(info.get('received_timestamp') or 0)))
        return out

    def destroy(self) -> None:
        """Destroy the subscription (idempotent)."""
        if self._handle is not None:
            self._handle.destroy_when_not_in_use()
            self._handle = None
        if self._subscription is not None:
            self._node.destroy_subscription(self._subscription)
            self._subscription = None
