"""The plant's ``commands`` (std_msgs/Float64MultiArray, one θi per joint in ``joints`` order:
``ArrayCommandQueue``) and ``joint_trajectory`` (trajectory_msgs/JointTrajectory:
``TrajectoryQueue``), taken like input_angle's (``CommandQueue``), each at its arrival instant;
what they accept and reject: docs/ros-interface.md#joints-a-robot-in-one-plant.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import struct
from typing import Any, NamedTuple

from servo_backlash.core.model.trajectory import check_trajectory, Trajectory
from servo_backlash.nodes.commands import CommandQueue, Intake
from servo_backlash.nodes.interface import NS
from servo_backlash.nodes.throttle import Throttled

__all__ = ['ArrayCommandQueue', 'CommandQueues', 'float64_array_from_cdr',
           'joint_trajectory_from_cdr', 'TrajectoryCdr', 'TrajectoryQueue']

_U32 = (struct.Struct('>I'), struct.Struct('<I'))


class _Cdr:
    """A read cursor over one CDR-serialised message: ``at`` counts from the first byte after
    the 4-byte encapsulation header, to which each field is aligned; struct.error or
    ValueError (UnicodeDecodeError among them) for a message that is not CDR or is too short."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('not little- or big-endian CDR')
        self._u32, self._end = _U32[data[1]], '<' if data[1] else '>'
        self.body = memoryview(data)[4:]
        self.at = 0

    def count(self) -> int:
        """A uint32: a length or a sequence count."""
        self.at += -self.at % 4
        value = int(self._u32.unpack_from(self.body, self.at)[0])
        self.at += 4
        return value

    def time_ns(self) -> int:
        """A builtin_interfaces Time or Duration (int32 sec, uint32 nanosec) in ns."""
        self.at += -self.at % 4
        sec, nanosec = struct.unpack_from(f'{self._end}iI', self.body, self.at)
        self.at += 8
        return int(sec) * NS + int(nanosec)

    def string(self) -> str:
        length = self.count()  # with the terminating NUL
        if self.at + length > len(self.body):
            raise ValueError('a string beyond the data')
        text = bytes(self.body[self.at:self.at + max(length - 1, 0)]).decode('utf-8')
        self.at += length
        return text

    def _doubles_count(self) -> int:
        """A float64 sequence's count, the cursor then at its first element."""
        n = self.count()
        if n:
            self.at += -self.at % 8
        if self.at + 8 * n > len(self.body):
            raise ValueError('an array beyond the data')
        return n

    def doubles(self) -> tuple[float, ...]:
        n = self._doubles_count()
        values = struct.unpack_from(f'{self._end}{n}d', self.body, self.at)
        self.at += 8 * n
        return values

    def skip_doubles(self) -> int:
        """A float64 sequence passed over: its length."""
        n = self._doubles_count()
        self.at += 8 * n
        return n


def float64_array_from_cdr(data: bytes) -> tuple[float, ...] | None:
    """The ``data`` of a CDR-serialised std_msgs/msg/Float64MultiArray (None if malformed)."""
    try:
        cdr = _Cdr(data)
        for _ in range(cdr.count()):  # layout.dim: label, size, stride
            length = cdr.count()  # (not ``cdr.at += cdr.count()``: that reads ``at`` first)
            cdr.at += length
            cdr.count()
            cdr.count()
        cdr.count()  # layout.data_offset
        return cdr.doubles()
    except (struct.error, ValueError):
        return None


class TrajectoryCdr(NamedTuple):
    """What the plant reads of a trajectory_msgs/msg/JointTrajectory: ``header.stamp`` [ns],
    ``joint_names``, and of each point its ``time_from_start`` [ns], its ``positions`` and the
    lengths of its ``velocities``, ``accelerations`` and ``effort``."""

    stamp_ns: int
    joint_names: tuple[str, ...]
    offsets_ns: tuple[int, ...]
    positions: tuple[tuple[float, ...], ...]
    derivative_counts: tuple[tuple[int, int, int], ...]


def joint_trajectory_from_cdr(data: bytes) -> TrajectoryCdr | None:
    """A CDR-serialised trajectory_msgs/msg/JointTrajectory, read by hand (rclpy's
    deserialize_message builds every field as Python objects, at several times the cost, in
    the tick); None if malformed (truncated, a length beyond the data, a name not UTF-8)."""
    try:
        cdr = _Cdr(data)
        stamp = cdr.time_ns()
        cdr.string()  # header.frame_id
        names = tuple(cdr.string() for _ in range(cdr.count()))
        points = cdr.count()
        if 4 * points > len(cdr.body) - cdr.at:  # each point takes at least 4 bytes
            return None
        offsets, positions, counts = [], [], []
        for _ in range(points):
            positions.append(cdr.doubles())
            counts.append((cdr.skip_doubles(), cdr.skip_doubles(), cdr.skip_doubles()))
            offsets.append(cdr.time_ns())
    except (struct.error, ValueError):  # UnicodeDecodeError is a ValueError
        return None
    return TrajectoryCdr(stamp, names, tuple(offsets), tuple(positions), tuple(counts))


class _WholeMessageQueue(CommandQueue):
    """A command queue whose messages are taken or refused whole (counted, and warned about
    at most once a second)."""

    def __init__(self, intake: Intake, logger: Any, clock: Callable[[], int | None],
                 arrival_scale: Callable[[], float], core_ns: Callable[[], int],
                 input_limit: float) -> None:
        super().__init__(intake, logger, clock, arrival_scale, core_ns,
                         lambda value, ns: None, input_limit)
        self._warn_values = Throttled(logger, 1.0)

    def _named(self) -> str:
        """One command as the warnings name it."""
        return f'a {self.topic} message'

    def _refuse(self, reason: str) -> None:
        self.rejected += 1
        self._warn_values.warning(f'rejected {self._named()} whole: {reason}')


class ArrayCommandQueue(_WholeMessageQueue):
    """``commands`` messages of ``count`` values (one per joint), applied by ``apply(values
    [rad], ns)`` each at its arrival instant (the other arguments: as ``CommandQueue``)."""

    def __init__(self, intake: Intake, logger: Any, clock: Callable[[], int | None],
                 arrival_scale: Callable[[], float], core_ns: Callable[[], int],
                 apply: Callable[[Sequence[float], int], None], input_limit: float,
                 count: int, topic: str = 'commands') -> None:
        super().__init__(intake, logger, clock, arrival_scale, core_ns, input_limit)
        self._apply_values, self._count, self.topic = apply, count, topic

    def _apply_one(self, data: bytes, ns: int) -> None:
        values = float64_array_from_cdr(data)
        if values is None:
            self._refuse(f'{len(data)} bytes are not a serialised std_msgs/msg/Float64MultiArray')
            return
        if len(values) != self._count:
            self._refuse(f'{len(values)} values for {self._count} joints')
            return
        for index, value in enumerate(values):
            if not math.isfinite(value) or abs(value) > self.input_limit:
                self._refuse(f'data[{index}] = {value!r}: each must be finite with |value| <= '
                             f'input_limit = {self.input_limit!r} rad')
                return
        self._apply_values(values, ns)
        self.accepted += 1


class TrajectoryQueue(_WholeMessageQueue):
    """``joint_trajectory`` messages (trajectory_msgs/JointTrajectory), checked whole at
    their arrival instant (``trajectory.check_trajectory``): a bad one is rejected, counted
    and warned about (at most once a second) and changes nothing; ``apply(trajectory, ns)``
    takes a good one. ``velocities``/``accelerations`` are not used (one warning)."""

    topic = 'joint_trajectory'

    def __init__(self, intake: Intake, logger: Any, clock: Callable[[], int | None],
                 arrival_scale: Callable[[], float], core_ns: Callable[[], int],
                 apply: Callable[[Trajectory, int], None], input_limit: float,
                 joints: Sequence[str]) -> None:
        super().__init__(intake, logger, clock, arrival_scale, core_ns, input_limit)
        self._apply_trajectory, self._joints = apply, tuple(joints)
        self._logger = logger
        self._warned_derivatives = False

    def _apply_one(self, data: bytes, ns: int) -> None:
        msg = joint_trajectory_from_cdr(data)
        if msg is None:
            self._refuse(f'{len(data)} bytes are not a serialised '
                         'trajectory_msgs/msg/JointTrajectory')
            return
        names, offsets, positions = msg.joint_names, msg.offsets_ns, msg.positions
        reason = check_trajectory(names, self._joints, offsets, positions, self.input_limit)
        if reason:
            self._refuse(reason)
            return
        unused = [field for column, field in enumerate(('velocities', 'accelerations'))
                  if any(point[column] for point in msg.derivative_counts)]
        if unused and not self._warned_derivatives:
            self._warned_derivatives = True
            self._logger.warning(
                f'joint_trajectory: {" and ".join(unused)} are not used (linear '
                'interpolation of the positions only)')
        self._apply_trajectory(Trajectory(
            tuple(self._joints.index(name) for name in names), offsets, positions,
            msg.stamp_ns or ns), ns)
        self.accepted += 1

    def _named(self) -> str:
        return 'a joint_trajectory'


class CommandQueues:
    """Several command queues taken as one (``CommandQueue``'s interface): the plant's
    ``commands`` and ``joint_trajectory``, each in its own arrival order."""

    def __init__(self, queues: Sequence[CommandQueue]) -> None:
        self._queues = tuple(queues)

    def __len__(self) -> int:
        return sum(len(queue) for queue in self._queues)

    @property
    def accepted(self) -> int:
        return sum(queue.accepted for queue in self._queues)

    @property
    def rejected(self) -> int:
        return sum(queue.rejected for queue in self._queues)

    @property
    def input_limit(self) -> float:
        return self._queues[0].input_limit

    @input_limit.setter
    def input_limit(self, value: float) -> None:
        for queue in self._queues:
            queue.input_limit = value

    def take(self, now: int, deadline: float | None = None) -> int:
        return min(queue.take(now, deadline) for queue in self._queues)

    def reject_all(self) -> None:
        for queue in self._queues:
            queue.reject_all()

    def restart(self, now: int) -> None:
        for queue in self._queues:
            queue.restart(now)
