"""The plant node's time: the node clock, or time the plant owns (``publish_clock``).

``NodeTime`` reads the node's clock (the system clock, or /clock with ``use_sim_time``: no
reading before the first message); ``OwnedTime`` is steady wall time since start-up times
``time_scale``, published on /clock, with the samples on a grid of 1/publish_rate simulated
seconds (docs/ros-interface.md#time). Either gives the time (integer ns), the timer period and
clock, when a tick is late, and how a command's age maps to simulated time.
"""

from __future__ import annotations

import time as wall

from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from servo_backlash.nodes import messages
from servo_backlash.nodes.interface import NS, RELIABLE
from servo_backlash.nodes.throttle import Throttled

__all__ = ['NodeTime', 'OwnedTime', 'TimeSource', 'time_source']

MIN_TICK_S = 0.002  # shortest timer period [s of wall time]
LATE = 1.5  # a tick interval over this many (expected) periods is late


class TimeSource:
    """What the plant ``node`` asks of its time: sample period ``period_ns`` [ns of simulated
    time], timer period ``tick_s`` and expected tick interval ``expected_s`` [s of wall time]."""

    topics: tuple[str, ...] = ()  # topics the time source publishes (for the ready line)
    grid = False  # samples on a fixed grid (``grid_until``), else one at each tick

    def __init__(self, node: Node, period_ns: int, tick_s: float, expected_s: float) -> None:
        self._node = node
        self.period_ns = period_ns
        self.tick_s = tick_s
        self.late_s = LATE * max(expected_s, MIN_TICK_S)  # a longer interval is late [s]
        # The clock of the node's timers (None: the node clock).
        self.timer_clock: Clock | None = None
        # The time origin at start-up [ns]; None: the first valid reading.
        self.start_ns: int | None = None

    def now_ns(self) -> int | None:
        """The current time [ns]; None while the clock is not valid."""
        raise NotImplementedError

    def arrival_scale(self) -> float:
        """Simulated ns per ns of wall time by which a command's arrival precedes now (0: it
        counts as arriving when it is taken)."""
        raise NotImplementedError

    def grid_until(self, ns: int) -> range:
        """The grid instants [ns] up to ``ns`` not returned before (empty: no grid)."""
        del ns
        return range(0)

    def publish(self, ns: int) -> None:
        """After a tick whose state is complete up to ``ns``."""

    def check(self) -> None:
        """Steady 1 Hz housekeeping."""


class NodeTime(TimeSource):
    """The node clock: system time, or /clock with use_sim_time (ticks on that clock)."""

    def __init__(self, node: Node, period_ns: int) -> None:
        super().__init__(node, period_ns, period_ns / NS, period_ns / NS)

    def now_ns(self) -> int | None:
        now = int(self._node.get_clock().now().nanoseconds)
        # use_sim_time before the first /clock message (at start-up, or set at run time).
        return now if now > 0 else None

    def arrival_scale(self) -> float:
        clock = self._node.get_clock()
        simulated = isinstance(clock, ROSClock) and clock.ros_time_is_active
        return 0.0 if simulated else 1.0


class OwnedTime(TimeSource):
    """The plant owns time: ``time_scale`` x steady time since start-up, published on /clock,
    samples on the grid of ``period_ns``; ticks on the steady clock."""

    topics = ('/clock',)
    grid = True

    def __init__(self, node: Node, period_ns: int, time_scale: float) -> None:
        super().__init__(node, period_ns, max(period_ns / time_scale / NS, MIN_TICK_S),
                         period_ns / NS / time_scale)
        self._scale = time_scale
        self._start = wall.monotonic_ns()
        self._next = 0  # index of the next grid sample
        self.timer_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.start_ns = 0
        self._publisher = node.create_publisher(ClockMsg, '/clock', RELIABLE)
        self._warn_clocks = Throttled(node.get_logger(), 10.0)

    def now_ns(self) -> int | None:
        return round((wall.monotonic_ns() - self._start) * self._scale)

    def arrival_scale(self) -> float:
        return self._scale

    def grid_until(self, ns: int) -> range:
        first, last, period = self._next, ns // self.period_ns, self.period_ns
        if last < first:
            return range(0)
        self._next = last + 1
        return range(first * period, self._next * period, period)

    def publish(self, ns: int) -> None:
        self._publisher.publish(ClockMsg(clock=messages.stamp(ns)))

    def check(self) -> None:
        """A warning while another node publishes /clock too."""
        topic = self._publisher.topic_name
        writers = self._node.count_publishers(topic)
        if writers > 1:
            self._warn_clocks.warning(
                f'{writers} nodes publish {topic}: another plant with publish_clock (or '
                'a simulator) runs in this domain; nodes with use_sim_time see both '
                'clocks mixed')


def time_source(node: Node, period_ns: int, publish_clock: bool,
                time_scale: float) -> TimeSource:
    """``OwnedTime`` with ``publish_clock``, else ``NodeTime``."""
    return OwnedTime(node, period_ns, time_scale) if publish_clock else NodeTime(node, period_ns)
