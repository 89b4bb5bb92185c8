"""CommandQueue and EventQueue (nodes/commands.py) without ROS: a fake intake and fake clocks."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from servo_backlash.core.model.plant import Event, EventKind, PlantState
from servo_backlash.nodes import commands
from servo_backlash.nodes.commands import CommandQueue, EventQueue, float64_from_cdr

WALL_NOW = 5_000_000_000  # [ns, system clock] of every reading in these tests
CLOCK_NOW = 1_000_000  # [ns, plant clock] at that instant


class FakeIntake:
    """Messages as (CDR, arrival [ns, system clock]); ``take`` as CommandIntake's."""

    def __init__(self, messages: list[tuple[bytes, int]]) -> None:
        self.messages = messages

    def take(self, max_count: int | None = None) -> list[tuple[bytes, int]]:
        count = len(self.messages) if max_count is None else max_count
        taken, self.messages = self.messages[:count], self.messages[count:]
        return taken


class Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def cdr(value: float) -> bytes:
    return bytes(serialize_message(Float64(data=value)))


def queue(messages: list[tuple[bytes, int]], applied: list[tuple[float, int]],
          scale: float = 1.0, core_ns: int = 0) -> tuple[CommandQueue, Logger]:
    logger = Logger()
    return CommandQueue(
        FakeIntake(messages), logger, clock=lambda: CLOCK_NOW, arrival_scale=lambda: scale,
        core_ns=lambda: core_ns, apply=lambda value, ns: applied.append((value, ns)),
        input_limit=100.0), logger


@pytest.fixture(autouse=True)
def fixed_wall(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands.wall, 'time_ns', lambda: WALL_NOW)


def test_float64_from_cdr() -> None:
    assert float64_from_cdr(cdr(2.5)) == 2.5
    assert float64_from_cdr(b'\x00\x01\x00') is None
    assert float64_from_cdr(b'\x01\x01\x00\x00' + bytes(8)) is None


def test_commands_apply_at_their_arrival_instants_in_order() -> None:
    applied: list[tuple[float, int]] = []
    commands_, _ = queue([(cdr(1.0), WALL_NOW - 300), (cdr(2.0), WALL_NOW - 100),
                          (cdr(3.0), 0)], applied, core_ns=CLOCK_NOW - 200)
    assert commands_.take(CLOCK_NOW) == CLOCK_NOW
    # Never before the core's time; an unknown arrival (0) is now.
    assert applied == [(1.0, CLOCK_NOW - 200), (2.0, CLOCK_NOW - 100), (3.0, CLOCK_NOW)]
    assert (commands_.accepted, commands_.rejected, len(commands_)) == (3, 0, 0)


def test_commands_after_now_wait_and_sim_time_places_them_at_the_reading() -> None:
    applied: list[tuple[float, int]] = []
    commands_, _ = queue([(cdr(1.0), WALL_NOW - 500)], applied, scale=0.0)
    assert commands_.take(CLOCK_NOW - 1) == CLOCK_NOW - 1
    assert applied == [] and len(commands_) == 1
    assert commands_.take(CLOCK_NOW) == CLOCK_NOW
    assert applied == [(1.0, CLOCK_NOW)]


def test_bad_commands_are_rejected_and_counted() -> None:
    applied: list[tuple[float, int]] = []
    commands_, logger = queue(
        [(b'\x00\x01', WALL_NOW), (cdr(float('nan')), WALL_NOW), (cdr(101.0), WALL_NOW),
         (cdr(-100.0), WALL_NOW)], applied)
    commands_.take(CLOCK_NOW)
    assert applied == [(-100.0, CLOCK_NOW)]
    assert (commands_.accepted, commands_.rejected) == (1, 3)
    assert 'not a serialised' in logger.lines[0] and 'input_limit = 100.0' in logger.lines[1]


def test_a_passed_deadline_leaves_the_state_complete_before_the_first_left(
        monkeypatch: pytest.MonkeyPatch) -> None:
    applied: list[tuple[float, int]] = []
    commands_, _ = queue([(cdr(1.0), WALL_NOW - 300), (cdr(2.0), WALL_NOW - 100)], applied)
    monkeypatch.setattr(commands.wall, 'perf_counter', lambda: 10.0)
    assert commands_.take(CLOCK_NOW, deadline=9.0) == CLOCK_NOW - 301
    assert applied == [] and len(commands_) == 2
    assert commands_.take(CLOCK_NOW, deadline=None) == CLOCK_NOW
    assert [value for value, _ in applied] == [1.0, 2.0]


def test_more_than_the_take_limit_complete_up_to_the_last_taken(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands, 'TAKE_LIMIT', 2)
    applied: list[tuple[float, int]] = []
    commands_, _ = queue([(cdr(float(k)), WALL_NOW - 10 + k) for k in range(3)], applied)
    assert commands_.take(CLOCK_NOW, deadline=1e300) == CLOCK_NOW - 9
    assert [value for value, _ in applied] == [0.0, 1.0]


def test_restart_and_reject_all() -> None:
    applied: list[tuple[float, int]] = []
    commands_, logger = queue([(cdr(1.0), WALL_NOW)], applied)
    commands_.take(CLOCK_NOW - 1)  # taken, not yet due
    commands_.restart(7)
    assert commands_.take(7) == 7 and applied == [(1.0, 7)]
    commands_, logger = queue([(cdr(1.0), WALL_NOW), (cdr(2.0), WALL_NOW)], applied)
    commands_.reject_all()
    assert commands_.rejected == 2 and 'clock is not valid' in logger.lines[0]


def events(count: int) -> list[Event]:
    state = PlantState(motor_angle=0.0, load_angle=0.0, input_angle=0.0)
    return [Event(0.001 * k, EventKind.REVERSAL, state) for k in range(count)]


def test_events_within_the_deadline_but_at_least_one(monkeypatch: pytest.MonkeyPatch) -> None:
    published: list[bytes] = []
    queue_ = EventQueue(published.append)
    queue_.extend(events(3))
    now = [10.0]
    monkeypatch.setattr(commands.wall, 'perf_counter', lambda: now[0])
    assert queue_.start_tick(9.0, 1.0) == pytest.approx(9.6)
    assert queue_.deadline == pytest.approx(9.2)
    queue_.publish_some(0)
    assert len(published) == 1 and len(queue_) == 2
    queue_.after_commands(10.0, 1.0)  # commands left time: half the period
    assert queue_.deadline == pytest.approx(10.5)
    queue_.after_commands(9.0, 1.0)  # they took it: a fifth after them, at most 80 %
    assert queue_.deadline == pytest.approx(9.8)
    assert queue_.start_poll(9.0, 0.002) == pytest.approx(9.0012)
    assert queue_.deadline == pytest.approx(9.001)
    queue_.publish_all(0)
    assert len(published) == 3 and len(queue_) == 0
