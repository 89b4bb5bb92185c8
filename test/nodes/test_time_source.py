"""The plant's time sources (nodes/time_source.py) on a stand-in node: no ROS participant."""

from __future__ import annotations

from typing import Any, cast

import pytest
from rclpy.node import Node

from servo_backlash.nodes import time_source as module
from servo_backlash.nodes.time_source import NodeTime, OwnedTime, time_source

MS = 1_000_000  # [ns]


class Reading:
    def __init__(self, ns: int) -> None:
        self.nanoseconds = ns


class StandInClock:
    def __init__(self, ns: int) -> None:
        self.ns = ns

    def now(self) -> Reading:
        return Reading(self.ns)


class StandInPublisher:
    topic_name = '/clock'

    def __init__(self) -> None:
        self.published: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.published.append(msg)


class StandInNode:
    """What the time sources call on the plant node."""

    def __init__(self, clock_ns: int = 0) -> None:
        self.clock = StandInClock(clock_ns)
        self.publisher = StandInPublisher()
        self.writers = 1
        self.warnings: list[str] = []

    def get_clock(self) -> StandInClock:
        return self.clock

    def create_publisher(self, *args: Any) -> StandInPublisher:
        return self.publisher

    def get_logger(self) -> StandInNode:
        return self

    def warning(self, text: str) -> None:
        self.warnings.append(text)

    def count_publishers(self, topic: str) -> int:
        return self.writers


def node(clock_ns: int = 0) -> tuple[Node, StandInNode]:
    stand_in = StandInNode(clock_ns)
    return cast(Node, stand_in), stand_in


def test_node_time_reads_the_node_clock_valid_once_past_zero() -> None:
    as_node, stand_in = node()
    time = time_source(as_node, 2 * MS, publish_clock=False, time_scale=1.0)
    assert isinstance(time, NodeTime) and not time.grid and time.timer_clock is None
    assert time.now_ns() is None  # use_sim_time before /clock
    stand_in.clock.ns = 123
    assert time.now_ns() == 123
    assert time.arrival_scale() == 1.0  # the stand-in clock is not ROS time
    assert (time.tick_s, time.late_s, time.start_ns) == (0.002, 0.003, None)
    assert time.grid_until(10 * MS) == range(0)
    fast = NodeTime(as_node, MS // 10)  # 10 kHz: ticks as fast, late after 1.5 x 2 ms
    assert (fast.tick_s, fast.late_s) == (0.0001, 0.003)


def test_owned_time_scales_steady_time_and_samples_a_grid(
        monkeypatch: pytest.MonkeyPatch) -> None:
    steady = [1_000 * MS]
    monkeypatch.setattr(module.wall, 'monotonic_ns', lambda: steady[0])
    as_node, stand_in = node()
    time = time_source(as_node, 5 * MS, publish_clock=True, time_scale=20.0)
    assert isinstance(time, OwnedTime) and time.grid and time.start_ns == 0
    assert time.topics == ('/clock',) and time.arrival_scale() == 20.0
    assert time.tick_s == 0.002  # 5 ms / 20, at least 2 ms
    assert time.late_s == pytest.approx(0.003)
    steady[0] += 2 * MS
    assert time.now_ns() == 40 * MS
    assert list(time.grid_until(12 * MS)) == [0, 5 * MS, 10 * MS]
    assert list(time.grid_until(14 * MS)) == []
    assert list(time.grid_until(15 * MS)) == [15 * MS]
    time.publish(15 * MS)
    assert stand_in.publisher.published[0].clock.nanosec == 15 * MS
    time.check()
    stand_in.writers = 2
    time.check()
    assert len(stand_in.warnings) == 1 and '2 nodes publish /clock' in stand_in.warnings[0]
