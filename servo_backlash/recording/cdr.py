"""Minimal CDR decoding of std_msgs/Float64 and sensor_msgs/JointState (vectorised) and of
diagnostic_msgs/DiagnosticStatus (one message at a time).

A serialized ROS 2 message is a 4-byte encapsulation header (``00 01`` little-endian CDR,
``00 00`` big-endian, then 2 option bytes) and the fields in order, each aligned to its own
size relative to the first byte after the header. A string is a uint32 length (counting
its NUL), the bytes and the NUL; a sequence is a uint32 count and its elements; an empty
float64 sequence has no padding after its count. JointState is ``Header{Time{int32 sec,
uint32 nanosec}, string frame_id}, string[] name, float64[] position, velocity, effort``.
Serializers may append padding after the last field (rclpy's adds up to 8 bytes): ignored.

Messages of one channel in one chunk almost always share one *layout* (frame_id length,
joint names, array lengths), so the layout of one message is parsed in Python and every
message that provably shares it (same structural bytes) is decoded with numpy gathers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import struct

import numpy as np
from numpy.typing import NDArray

from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.mcap_scan import LOG_TIME_AT, MESSAGE_HEADER, RECORD_PREFIX

__all__ = ['JointLayout', 'joint_layout', 'decode_float64', 'decode_joint_states',
           'JointBatch', 'record_fields', 'rows', 'decode_status', 'status_records']

Int64Array = NDArray[np.int64]
FloatArray = NDArray[np.float64]
_MAX_LAYOUTS = 8


def rows(buffer: NDArray[np.uint8], starts: Int64Array, width: int) -> NDArray[np.uint8]:
    """``buffer[starts[i]:starts[i] + width]`` stacked: a strided view when evenly spaced."""
    count = len(starts)
    if count > 1:
        step = int(starts[1] - starts[0])
        if (step >= width and int(starts[-1]) + width <= len(buffer)
                and np.all(np.diff(starts) == step)):
            return np.lib.stride_tricks.as_strided(
                buffer[int(starts[0]):], shape=(count, width), strides=(step, 1),
                writeable=False)
    return buffer[starts[:, None] + np.arange(width, dtype=np.int64)[None, :]]


def _column(matrix: NDArray[np.uint8], offset: int, dtype: str) -> NDArray[np.generic]:
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(matrix[:, offset:offset + size]).view(dtype).reshape(-1)


def record_fields(buffer: NDArray[np.uint8], offsets: Int64Array
                  ) -> tuple[Int64Array, Int64Array, Int64Array]:
    """For Message records at ``offsets``: (log time ns, data start, data length)."""
    matrix = rows(buffer, offsets, MESSAGE_HEADER)
    lengths = _column(matrix, 1, '<u8').astype(np.int64)
    log_time = _column(matrix, LOG_TIME_AT, '<u8').astype(np.int64)
    return log_time, offsets + MESSAGE_HEADER, lengths - (MESSAGE_HEADER - RECORD_PREFIX)


def status_records(buffer: NDArray[np.uint8], offsets: Int64Array) -> list[tuple[int, bytes]]:
    """(log time ns, message data) of the Message records at ``offsets``, one by one (for
    the few DiagnosticStatus messages, decoded later by ``decode_status``)."""
    log_ns, starts, sizes = record_fields(buffer, offsets)
    return [(when, buffer[first:first + size].tobytes()) for when, first, size
            in zip(log_ns.tolist(), starts.tolist(), sizes.tolist(), strict=True)]


def _little(matrix: NDArray[np.uint8], sizes: Int64Array, need: int,
            what: str) -> NDArray[np.bool_]:
    """Per message: True for little-endian CDR; RecordingError if not CDR or too short."""
    if np.any(sizes < need) or np.any(matrix[:, 0] != 0):
        raise RecordingError(f'{what}: message too short or not CDR')
    kind = matrix[:, 1]
    if np.any(kind > 1):
        raise RecordingError(f'{what}: unsupported CDR encapsulation {int(kind.max())}')
    return np.asarray(kind == 1)


def decode_float64(buffer: NDArray[np.uint8], starts: Int64Array, sizes: Int64Array,
                   what: str) -> FloatArray:
    """The ``data`` field of std_msgs/Float64 messages whose CDR starts at ``starts``."""
    if np.any(sizes < 12):
        raise RecordingError(f'{what}: message too short for a Float64')
    matrix = rows(buffer, starts, 12)
    little = _little(matrix, sizes, 12, what)
    values = _column(matrix, 4, '<f8').astype(np.float64)
    if not little.all():
        values[~little] = _column(matrix[~little], 4, '>f8')
    return values


@dataclass(frozen=True)
class JointLayout:
    """Where the fields of one JointState message lie (byte offsets from its CDR start).

    ``runs`` are the [start, end) byte ranges that fix the layout: the endianness byte,
    the frame_id length, the names count, each name's length and text, the three array
    counts. ``position`` and ``velocity`` are the offsets of each array's first float
    (-1 if empty); ``end`` is where the effort array ends.
    """

    little: bool
    names: tuple[str, ...]
    runs: tuple[tuple[int, int], ...]
    position: int
    position_count: int
    velocity: int
    velocity_count: int
    end: int


def joint_layout(data: bytes | memoryview, what: str) -> JointLayout:
    """Parse the layout of one serialized JointState (``data``: CDR with its header)."""
    if len(data) < 4 or data[0] != 0 or data[1] > 1:
        raise RecordingError(f'{what}: not little- or big-endian CDR')
    little = data[1] == 1
    u32 = struct.Struct('<I' if little else '>I')
    runs: list[tuple[int, int]] = [(1, 2)]
    position = 12  # after the header (4) and the stamp (8)

    def take_u32() -> int:
        nonlocal position
        position = (position - 4 + 3) // 4 * 4 + 4
        runs.append((position, position + 4))
        (value,) = u32.unpack_from(data, position)
        position += 4
        return int(value)

    def take_array() -> tuple[int, int]:
        nonlocal position
        count = take_u32()
        if count == 0:
            return -1, 0
        position = (position - 4 + 7) // 8 * 8 + 4
        first = position
        position += 8 * count
        return first, count

    try:
        frame_length = take_u32()  # frame_id: its text moves nothing, its length does
        position += frame_length
        names: list[str] = []
        for _ in range(take_u32()):
            length = take_u32()
            runs.append((position, position + length))
            names.append(bytes(data[position:position + length]).rstrip(b'\0').decode())
            position += length
        first_position, position_count = take_array()
        first_velocity, velocity_count = take_array()
        take_array()  # effort
    except (struct.error, UnicodeDecodeError) as error:
        raise RecordingError(f'{what}: malformed JointState CDR ({error})') from None
    if position > len(data):
        raise RecordingError(f'{what}: JointState CDR shorter than its fields')
    return JointLayout(little, tuple(names), tuple(runs), first_position, position_count,
                       first_velocity, velocity_count, position)


@dataclass(frozen=True)
class JointBatch:
    """Decoded JointState fields, one row per message: stamp (ns) and per-joint values."""

    stamp_ns: Int64Array
    position: FloatArray  # shape (messages, joints)
    velocity: FloatArray  # NaN where the message has no velocity array


def _same_layout(matrix: NDArray[np.uint8], layout: JointLayout) -> NDArray[np.bool_]:
    probe = np.concatenate([np.arange(start, stop) for start, stop in layout.runs])
    structure = matrix[:, probe]
    return np.asarray((structure == structure[0]).all(axis=1))


def _fill(batch: JointBatch, members: Int64Array, matrix: NDArray[np.uint8],
          layout: JointLayout, columns: Sequence[int]) -> None:
    order = '<' if layout.little else '>'
    sec = _column(matrix, 4, order + 'i4').astype(np.int64)
    nanosec = _column(matrix, 8, order + 'u4').astype(np.int64)
    batch.stamp_ns[members] = sec * 1_000_000_000 + nanosec
    for column, joint in enumerate(columns):
        batch.position[members, column] = _column(
            matrix, layout.position + 8 * joint, order + 'f8')
        if layout.velocity_count == len(layout.names):
            batch.velocity[members, column] = _column(
                matrix, layout.velocity + 8 * joint, order + 'f8')


def decode_joint_states(buffer: NDArray[np.uint8], starts: Int64Array, sizes: Int64Array,
                        joint_names: Sequence[str], what: str) -> JointBatch:
    """Stamps, positions and velocities of ``joint_names`` from JointState messages.

    Each pass parses the first message not yet decoded and decodes, at once, all the
    others with byte-identical structure; after _MAX_LAYOUTS passes, one message a pass.
    """
    count = len(starts)
    batch = JointBatch(np.empty(count, dtype=np.int64),
                       np.empty((count, len(joint_names)), dtype=np.float64),
                       np.full((count, len(joint_names)), np.nan, dtype=np.float64))
    todo = np.arange(count, dtype=np.int64)
    passes = 0
    while todo.size:
        start, size = int(starts[todo[0]]), int(sizes[todo[0]])
        layout = joint_layout(buffer[start:start + size].tobytes(), what)
        columns = _columns(layout, joint_names, what)
        candidates = todo[sizes[todo] >= layout.end] if passes < _MAX_LAYOUTS else todo[:1]
        matrix = rows(buffer, starts[candidates], layout.end)
        same = _same_layout(matrix, layout)
        members = candidates if same.all() else candidates[same]
        _fill(batch, members, matrix if same.all() else matrix[same], layout, columns)
        todo = todo[~np.isin(todo, members)] if members.size < todo.size else todo[:0]
        passes += 1
    return batch


def _columns(layout: JointLayout, joint_names: Sequence[str], what: str) -> list[int]:
    columns = []
    for name in joint_names:
        if name not in layout.names:
            raise RecordingError(
                f'{what}: no joint {name!r} in JointState names {list(layout.names)}')
        columns.append(layout.names.index(name))
    if layout.position_count < len(layout.names):
        raise RecordingError(f'{what}: JointState has {len(layout.names)} names but '
                             f'{layout.position_count} positions')
    return columns


def decode_status(data: bytes, what: str) -> tuple[str, dict[str, str]]:
    """(name, values as key -> value) of one serialized diagnostic_msgs/DiagnosticStatus.

    The fields are ``byte level, string name, string message, string hardware_id,
    KeyValue[] values`` with ``KeyValue{string key, string value}``.
    """
    if len(data) < 4 or data[0] != 0 or data[1] > 1:
        raise RecordingError(f'{what}: not little- or big-endian CDR')
    u32 = struct.Struct('<I' if data[1] == 1 else '>I')
    position = 5  # the header (4) and the level byte

    def take_string() -> str:
        nonlocal position
        position = (position - 4 + 3) // 4 * 4 + 4
        (length,) = u32.unpack_from(data, position)
        position += 4
        if length == 0 or position + length > len(data):
            raise RecordingError(f'{what}: malformed DiagnosticStatus CDR')
        text = bytes(data[position:position + length - 1]).decode()
        position += length
        return text

    try:
        name = take_string()
        take_string()  # message
        take_string()  # hardware_id
        position = (position - 4 + 3) // 4 * 4 + 4
        (count,) = u32.unpack_from(data, position)
        position += 4
        values: dict[str, str] = {}
        for _ in range(count):
            key = take_string()
            values[key] = take_string()
    except (struct.error, UnicodeDecodeError) as error:
        raise RecordingError(f'{what}: malformed DiagnosticStatus CDR ({error})') from None
    return name, values
