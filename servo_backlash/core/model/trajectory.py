"""Trajectories of the plant's joints, sampled as a controller does (no rclpy here).

What a trajectory does to θi (``joint_trajectory``: docs/ros-interface.md): from where each
joint's command stands at its start, the linear interpolation between the points, sampled on
the plant's time grid (core offsets ``k * period_ns`` from the time origin) and held in
between, then the last point; a trajectory that starts replaces the running one. From the
plant's one ``trajectory`` event per joint at a start (one with no points for each joint of a
replaced trajectory the new one leaves out) and ``samples`` the inputs the plant applied follow
exactly (``applied_inputs``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math

__all__ = ['Trajectory', 'Running', 'check_trajectory', 'value_at', 'first_sample',
           'samples', 'points_text', 'points_from_text', 'TRAJECTORY_KIND', 'applied_inputs',
           'event_values']

TRAJECTORY_KIND = 'trajectory'  # the plant's record of a started trajectory (not a core event)


@dataclass(frozen=True)
class Trajectory:
    """An accepted trajectory: the plant's joint indices it names, each point's
    time_from_start [ns] (increasing, >= 0) and θi [rad] per named joint, its start [ns]."""

    joints: tuple[int, ...]
    offsets_ns: tuple[int, ...]
    positions: tuple[tuple[float, ...], ...]
    start_ns: int


def check_trajectory(
        names: Sequence[str], known: Sequence[str], offsets_ns: Sequence[int],
        positions: Sequence[Sequence[float]], input_limit: float) -> str | None:
    """Why a trajectory cannot be taken, or None."""
    if not names:
        return 'joint_names is empty'
    for name in names:
        if name not in known:
            return f'unknown joint {name!r} (the joints: {", ".join(known)})'
    if len(set(names)) != len(names):
        return 'a joint is named twice in joint_names'
    if not offsets_ns:
        return 'no points'
    for index, (offset, values) in enumerate(zip(offsets_ns, positions, strict=True)):
        if len(values) != len(names):
            return (f'points[{index}] has {len(values)} positions for {len(names)} '
                    'joint_names')
        if offset < 0:
            return f'points[{index}].time_from_start is negative'
        if index and offset <= offsets_ns[index - 1]:
            return (f'points[{index}].time_from_start is not after points[{index - 1}]\'s '
                    '(times must increase)')
        for value in values:
            if not math.isfinite(value) or abs(value) > input_limit:
                return (f'points[{index}] has {value!r}: each position must be finite with '
                        f'|value| <= input_limit = {input_limit!r} rad')
    return None


def value_at(offsets_ns: Sequence[int], values: Sequence[float], start_value: float,
             rel_ns: int) -> float:
    """θi ``rel_ns`` after the start: the linear interpolation from ``start_value`` at 0
    (unless the first point is at 0) through the points; the last point's value after it."""
    if rel_ns >= offsets_ns[-1]:
        return values[-1]
    before_ns, before = 0, start_value
    for offset, value in zip(offsets_ns, values, strict=True):
        if rel_ns < offset:
            return before + (value - before) * ((rel_ns - before_ns) / (offset - before_ns))
        before_ns, before = offset, value
    return values[-1]


def first_sample(active_ns: int, period_ns: int) -> int:
    """The first grid offset k * period_ns at or after ``active_ns`` (offsets from the time
    origin)."""
    return -(-active_ns // period_ns) * period_ns


def samples(start_ns: int, active_ns: int, period_ns: int, offsets_ns: Sequence[int],
            values: Sequence[float], start_value: float, until_ns: int | None = None,
            ) -> list[tuple[int, float]]:
    """(grid offset [ns], θi) of every sample of one joint's trajectory, from ``active_ns``
    until the last point's value is applied (or before ``until_ns``, when replaced). Offsets
    from the time origin; ``start_ns`` the trajectory's start on that axis."""
    out = []
    at = first_sample(active_ns, period_ns)
    while until_ns is None or at < until_ns:
        rel = at - start_ns
        out.append((at, value_at(offsets_ns, values, start_value, rel)))
        if rel >= offsets_ns[-1]:
            break
        at += period_ns
    return out


class Running:
    """A trajectory being sampled (offsets from the time origin [ns])."""

    def __init__(self, trajectory: Trajectory, start_ns: int, active_ns: int, period_ns: int,
                 start_values: Sequence[float]) -> None:
        self.trajectory = trajectory
        self.start_ns, self.period_ns = start_ns, period_ns
        self.start_values = tuple(start_values)
        self.next_ns: int | None = first_sample(active_ns, period_ns)
        self._columns = [tuple(point[i] for point in trajectory.positions)
                         for i in range(len(trajectory.joints))]

    def take(self) -> tuple[int, list[float]]:
        """The next sample: its offset and θi per named joint; ``next_ns`` moves on (None
        after the last)."""
        at = self.next_ns
        assert at is not None
        rel = at - self.start_ns
        offsets = self.trajectory.offsets_ns
        values = [value_at(offsets, column, start, rel)
                  for column, start in zip(self._columns, self.start_values, strict=True)]
        self.next_ns = None if rel >= offsets[-1] else at + self.period_ns
        return at, values


def points_text(offsets_ns: Sequence[int], values: Sequence[float]) -> str:
    """A joint's points as the trajectory event states them: ``ns:value`` (repr) pairs."""
    return ' '.join(f'{offset}:{value!r}' for offset, value in zip(offsets_ns, values,
                                                                     strict=True))


def event_values(time: float, stamp_ns: int, joint: str, start_value: float, start_ns: int,
                 period_ns: int, points: str) -> list[tuple[str, str]]:
    """The key/values of a joint's trajectory event, active at ``stamp_ns`` (core time
    ``time`` [s]) from θi = ``start_value``: what ``applied_inputs`` reads."""
    return [('time', repr(time)), ('stamp_ns', str(stamp_ns)), ('joint', joint),
            ('input_angle', repr(start_value)), ('start_ns', str(start_ns)),
            ('active_ns', str(stamp_ns)), ('period_ns', str(period_ns)), ('points', points)]


def points_from_text(text: str) -> tuple[tuple[int, ...], tuple[float, ...]]:
    pairs = [item.split(':') for item in text.split()]
    return tuple(int(a) for a, _ in pairs), tuple(float(b) for _, b in pairs)


def applied_inputs(events: Sequence[tuple[str, Mapping[str, str]]], origin_ns: int,
                   ) -> list[tuple[float, float]]:
    """The inputs (core time [s], θi [rad]) one joint's trajectories applied, from its
    ``trajectory`` events (kind, values) in order: each sampled until the next one of the
    joint starts."""
    out: list[tuple[float, float]] = []
    starts = [(kind, values) for kind, values in events if kind == TRAJECTORY_KIND]
    for index, (_, values) in enumerate(starts):
        offsets, points = points_from_text(values['points'])
        if not offsets:
            continue
        active = int(values['active_ns']) - origin_ns
        until = (int(starts[index + 1][1]['active_ns']) - origin_ns
                 if index + 1 < len(starts) else None)
        for at, value in samples(int(values['start_ns']) - origin_ns, active,
                                 int(values['period_ns']), offsets, points,
                                 float(values['input_angle']), until):
            out.append((at / 1_000_000_000, value))  # not interface.NS: no rclpy here
    return out
