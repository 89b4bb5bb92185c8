"""Message factories shared by the recording tests (imported by name: conftest.py puts
this folder on sys.path).

The CDR bytes come from rclpy's serializer (the bytes a ROS 2 subscription hands over) or
from rosbags' serializer; the expected values are the formulas below, never read back from
the code under test.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import struct
from typing import Any
import warnings

from mcap.exceptions import EndOfFile
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rclpy.serialization import serialize_message

T0_NS = 1_700_000_000_123_456_789
PERIOD_NS = 2_000_000  # 500 Hz
INPUT_EVERY = 5


def motor_angle(index: int) -> float:
    return 0.001 * index + math.sin(0.01 * index)


def load_angle(index: int) -> float:
    return 0.5 - 0.002 * index


def motor_velocity(index: int) -> float:
    return 0.1 * (index % 7) - 0.3


def load_velocity(index: int) -> float:
    return -0.05 * (index % 3)


def input_value(index: int) -> float:
    return math.cos(0.02 * index)


def log_time_ns(index: int) -> int:
    return T0_NS + index * PERIOD_NS


def header_stamp_ns(index: int) -> int:
    return 42_000_000_000 + index * PERIOD_NS


def joint_state_cdr(index: int, *, names: tuple[str, ...] = ('motor', 'load'),
                    frame_id: str = 'servo', velocity: bool = True) -> bytes:
    """rclpy-serialized JointState of sample ``index`` (effort filled: see note below).

    Note: rclpy's serialize_message pads a JointState with an empty effort array by 4-8
    uninitialised bytes, which rosbags' deserializer rejects (it allows 3); the wire
    payload has no such padding. test_reader checks that our reader ignores it.
    """
    from sensor_msgs.msg import JointState
    values = {'motor': (motor_angle(index), motor_velocity(index)),
              'load': (load_angle(index), load_velocity(index))}
    message = JointState()
    message.header.stamp.sec = header_stamp_ns(index) // 1_000_000_000
    message.header.stamp.nanosec = header_stamp_ns(index) % 1_000_000_000
    message.header.frame_id = frame_id
    message.name = list(names)
    message.position = [values.get(n, (7.0, 0.0))[0] for n in names]
    message.velocity = [values.get(n, (0.0, 7.0))[1] for n in names] if velocity else []
    message.effort = [1.5] * len(names)
    return _zero_joint_state_padding(bytes(serialize_message(message)))


def _zero_joint_state_padding(data: bytes) -> bytes:
    """``data`` (a little-endian JointState CDR) with its alignment padding set to zero.

    rclpy leaves the padding uninitialised, so the same message serialises to other bytes in
    every process; compressed chunks then differ in size and a test that fills a device of a
    set capacity would fail at another message each run.
    """
    out = bytearray(data)
    offset = 4  # after the encapsulation header; CDR aligns relative to here

    def align(size: int) -> None:
        nonlocal offset
        end = 4 + -(-(offset - 4) // size) * size
        out[offset:end] = bytes(end - offset)
        offset = end

    def count() -> int:
        nonlocal offset
        align(4)
        (value,) = struct.unpack_from('<I', out, offset)
        offset += 4
        return int(value)

    def string() -> None:
        nonlocal offset
        length = count()
        offset += length

    offset += 8  # stamp: sec, nanosec
    string()  # frame_id
    for _ in range(count()):  # name
        string()
    for _ in range(3):  # position, velocity, effort
        length = count()
        if length:
            align(8)
            offset += 8 * length
    if not 0 <= len(out) - offset <= 8:  # rclpy may add 4-8 bytes (see joint_state_cdr)
        raise AssertionError(f'JointState layout walk ended at {offset} of {len(out)} B')
    out[offset:] = bytes(len(out) - offset)
    return bytes(out)


def float64_cdr(value: float) -> bytes:
    from std_msgs.msg import Float64
    return bytes(serialize_message(Float64(data=value)))


@dataclass(frozen=True)
class Standard:
    """What ``write_standard`` wrote: counts per topic and the file."""

    path: Path
    samples: int
    inputs: int


def stream_messages(path: Path) -> list[Message]:
    """The Message records mcap's StreamReader yields before the file ends (an independent
    reader; no summary needed). A file cut inside a record's 8-byte length makes mcap raise
    struct.error instead of EndOfFile: that is its end too."""
    messages = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    messages.append(record)
        except (EndOfFile, struct.error):
            pass
    return messages


def mcap_ros2_messages(path: Path) -> tuple[list[Any], dict[str, int]]:
    """Every message of the file decoded by mcap_ros2 (another independent reader), and how
    many there are per topic."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
        messages = list(read_ros2_messages(str(path)))
    counts: dict[str, int] = {}
    for message in messages:
        counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
    return messages, counts
