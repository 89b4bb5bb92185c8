"""The plant node's commands and events, each within a share of the tick's wall time.

``CommandQueue`` takes what a ``CommandIntake`` (intake.py) received (at most ``TAKE_LIMIT`` at a
time), places each command at its arrival instant on the plant's clock and hands the valid ones
to the plant in arrival order, within ``COMMAND_SHARE`` of the tick: with a backlog left, the
tick samples just before the first command left. ``EventQueue`` publishes the core's events,
oldest first and CDR-encoded, after the tick's sample until a deadline, at least one a call, so
a burst of commands delays events, never samples; all of them at a restart or at shutdown.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
import math
import struct
import time as wall
from typing import Any, Protocol

from servo_backlash.core.model.plant import Event
from servo_backlash.nodes import messages
from servo_backlash.nodes.throttle import Throttled

__all__ = ['CommandQueue', 'EventQueue', 'Intake', 'float64_from_cdr']

TAKE_LIMIT = 4096  # commands taken into the node at a time
COMMAND_SHARE = 0.6  # of a tick period, for the commands
EVENT_SHARE = 0.5  # of a tick period, for the events when the commands left time
BUSY_EVENT_SHARE = 0.2  # of a tick period, for the events after (or while) commands took it
TICK_SHARE = 0.8  # of a tick period, for commands and events in all
_LE_DOUBLE, _BE_DOUBLE = struct.Struct('<d'), struct.Struct('>d')


def float64_from_cdr(data: bytes) -> float | None:
    """The value of a CDR-serialised std_msgs/msg/Float64 (None if malformed)."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    return float((_LE_DOUBLE if data[1] else _BE_DOUBLE).unpack_from(data, 4)[0])


class Intake(Protocol):
    """Where commands come from (``CommandIntake``)."""

    def take(self, max_count: int | None = None) -> list[tuple[bytes, int]]:
        """Received messages, oldest first: (CDR, arrival [ns, system clock; 0: unknown])."""
        ...


class CommandQueue:
    """input_angle commands from ``intake``, applied by ``apply(value [rad], ns)`` each at its
    arrival instant, in arrival order. ``clock()``: the plant's time [ns] (None while not
    valid); ``core_ns()``: the instant [ns] up to which the plant has run; ``arrival_scale()``:
    simulated ns per ns of wall time a command waited (``TimeSource``); ``input_limit``: the
    largest |command| accepted [rad]; ``logger`` warns (throttled) about rejected commands."""

    topic = 'input_angle'  # the command topic, as the warnings name it

    def __init__(self, intake: Intake, logger: Any, clock: Callable[[], int | None],
                 arrival_scale: Callable[[], float], core_ns: Callable[[], int],
                 apply: Callable[[float, int], None], input_limit: float) -> None:
        self._intake, self._clock, self._arrival_scale = intake, clock, arrival_scale
        self._core_ns, self._apply = core_ns, apply
        self.input_limit = input_limit
        self.accepted = self.rejected = 0
        self._arrived: deque[tuple[bytes, int]] = deque()  # taken, not yet due: (data, ns)
        self._warn_malformed = Throttled(logger, 1.0)
        self._warn_input = Throttled(logger, 1.0)
        self._warn_clock = Throttled(logger, 1.0)

    def __len__(self) -> int:
        """Commands taken, not yet due."""
        return len(self._arrived)

    def take(self, now: int, deadline: float | None = None) -> int:
        """Apply every command that arrived up to ``now``, each at the instant it arrived;
        later ones wait for the next call. The middleware stamps arrivals on the system
        clock; they map to the plant's clock through a reading of both (exact on the system
        clock; with use_sim_time, where wall delays do not map, a command counts as arriving
        when it is taken).

        Returns the instant up to which the state is complete: ``now``, or, if the
        ``deadline`` (``time.perf_counter``) passes with due commands left (a backlog after a
        burst or a stall), the instant just before the first of them: a tick then samples
        there, exact but late, instead of stalling until the backlog is gone."""
        emptied = self._collect(None if deadline is None else TAKE_LIMIT)
        arrived = self._arrived
        if not arrived:
            return now
        if not emptied:
            # More wait in the middleware, arrived after the last one taken: the state is
            # complete only up to that one.
            now = min(now, arrived[-1][1])
        earliest = self._core_ns()
        while arrived and arrived[0][1] <= now:
            if deadline is not None and wall.perf_counter() > deadline:
                return min(now, max(earliest, arrived[0][1] - 1))
            data, at = arrived.popleft()
            earliest = max(at, earliest)
            self._apply_one(data, earliest)
        return now

    def _collect(self, limit: int | None) -> bool:
        """Take what the middleware holds (``limit``: until that many are queued) with
        arrival instants on the plant's clock; True if the middleware is left empty."""
        room = None if limit is None else max(limit - len(self._arrived), 0)
        if room == 0:
            return False
        taken = self._intake.take(room)
        if not taken:
            return True
        scale = self._arrival_scale()
        reference, wall_now = self._clock(), wall.time_ns()
        assert reference is not None  # callers have a valid clock
        self._arrived.extend(
            (data, reference - round(max(wall_now - (
                received if 0 < received <= wall_now else wall_now), 0) * scale))
            for data, received in taken)
        return room is None or len(taken) < room

    def _apply_one(self, data: bytes, ns: int) -> None:
        """One serialised std_msgs/Float64 command, effective at ``ns`` if valid."""
        value = float64_from_cdr(data)
        if value is None:
            self.rejected += 1
            self._warn_malformed.warning(
                f'rejected input_angle: {len(data)} bytes are not a serialised '
                'std_msgs/msg/Float64')
            return
        if not math.isfinite(value) or abs(value) > self.input_limit:
            self.rejected += 1
            self._warn_input.warning(
                f'rejected input_angle {value!r}: must be finite with |value| <= '
                f'input_limit = {self.input_limit!r} rad')
            return
        self._apply(value, ns)
        self.accepted += 1

    def reject_all(self) -> None:
        """Before the clock is valid (use_sim_time without /clock) commands cannot be placed."""
        taken = self._intake.take()
        if taken:
            self.rejected += len(taken)
            self._warn_clock.warning(
                f'rejected {len(taken)} {self.topic} message(s): the clock is not valid yet '
                '(use_sim_time without /clock)')

    def restart(self, now: int) -> None:
        """The clock went back to ``now``: the commands taken, not yet due, are due then."""
        restamped = [(data, now) for data, _ in self._arrived]
        self._arrived.clear()
        self._arrived.extend(restamped)


class EventQueue:
    """Events waiting to be published, oldest first, by ``publish`` (the events publisher's:
    it takes serialised messages)."""

    def __init__(self, publish: Callable[[bytes], Any]) -> None:
        self._publish = publish
        # (event, its joint's name or None), a serialised message, or what serialises one
        self._pending: deque[tuple[Event, str | None] | bytes | Callable[[], bytes]] = deque()
        self.deadline = 0.0  # time.perf_counter until which ``publish_some`` goes on

    def __len__(self) -> int:
        return len(self._pending)

    def extend(self, events: Iterable[Event], joint: str | None = None) -> None:
        """Events of one joint (None: the single servo)."""
        self._pending.extend((event, joint) for event in events)

    def append_cdr(self, data: bytes | Callable[[], bytes]) -> None:
        """A serialised events message (or what serialises it, called when its turn comes:
        after the tick's sample), published in its turn."""
        self._pending.append(data)

    def start_tick(self, start: float, period_s: float) -> float:
        """A tick of ``period_s`` [s] from ``start`` (perf_counter): events may take a fifth of
        it while the commands are taken; returns the commands' deadline."""
        self.deadline = start + BUSY_EVENT_SHARE * period_s
        return start + COMMAND_SHARE * period_s

    def after_commands(self, start: float, period_s: float) -> None:
        """The tick's commands are applied: half the period when they left time, else a fifth
        after them, up to ``TICK_SHARE`` of the period in all."""
        self.deadline = max(start + EVENT_SHARE * period_s, min(
            wall.perf_counter() + BUSY_EVENT_SHARE * period_s, start + TICK_SHARE * period_s))

    def start_poll(self, start: float, period_s: float) -> float:
        """A poll for commands between ticks: half of ``period_s`` for the events; returns the
        commands' deadline."""
        self.deadline = start + EVENT_SHARE * period_s
        return start + COMMAND_SHARE * period_s

    def publish_some(self, origin_ns: int) -> None:
        """Until the deadline, but at least one a call, so that events never starve behind
        ticks that overrun their budget (a loaded machine catching up many grid samples)."""
        pending, publish = self._pending, self._publish
        if pending:
            publish(_cdr(pending.popleft(), origin_ns))
        deadline = self.deadline
        while pending and wall.perf_counter() < deadline:
            publish(_cdr(pending.popleft(), origin_ns))

    def publish_all(self, origin_ns: int) -> None:
        pending, publish = self._pending, self._publish
        while pending:
            publish(_cdr(pending.popleft(), origin_ns))


def _cdr(item: tuple[Event, str | None] | bytes | Callable[[], bytes], origin_ns: int) -> bytes:
    if isinstance(item, bytes):
        return item
    if callable(item):
        return item()
    return messages.event_cdr(item[0], origin_ns, item[1])
