"""What a node says about itself: one "ready" line, and whether it waits for /clock.

``ready_line`` names the node, the resolved topics it serves and its ROS domain id.
``ClockWatch`` logs one line while the node is on sim time with no /clock message yet (at
start-up, or once ``use_sim_time`` is set), and one when /clock comes (docs/ros-interface.md#time).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.clock import ROSClock

__all__ = ['ClockWatch', 'ready_line', 'waits_for_clock']


def ready_line(node: Any, topics: Sequence[str]) -> str:
    """'ready: /ns/name on ROS_DOMAIN_ID n; topics ...' for ``node`` and its ``topics``."""
    resolved = ', '.join(node.resolve_topic_name(topic) for topic in topics)
    return (f'ready: {node.get_fully_qualified_name()} on ROS_DOMAIN_ID '
            f'{node.context.get_domain_id()}; topics {resolved}')


def waits_for_clock(node: Any) -> bool:
    """True while the node's clock is ROS time that has not received a /clock message."""
    clock = node.get_clock()
    return (isinstance(clock, ROSClock) and clock.ros_time_is_active
            and clock.now().nanoseconds <= 0)


class ClockWatch:
    """Logs the transitions into and out of "waiting for /clock", once each."""

    def __init__(self, node: Any) -> None:
        self._node = node
        self._waiting = False

    def check(self, changed: bool = False) -> bool:
        """Log a transition; True if the clock is valid. ``changed``: use_sim_time was just
        set (a line says which time the node follows now, if it does not wait)."""
        node = self._node
        logger = node.get_logger()
        waiting = waits_for_clock(node)
        if waiting and not self._waiting:
            logger.info(f'{node.get_fully_qualified_name()} waits for /clock (use_sim_time is '
                        f'true and no clock message has come): it stands still until then')
        elif not waiting and self._waiting:
            logger.info(f'{node.get_fully_qualified_name()} received /clock: runs on sim time')
        elif changed and not waiting:
            sim = bool(node.get_parameter('use_sim_time').value)
            logger.info(f'{node.get_fully_qualified_name()} runs on '
                        f'{"sim time (/clock)" if sim else "the system clock"}')
        self._waiting = waiting
        return not waiting
