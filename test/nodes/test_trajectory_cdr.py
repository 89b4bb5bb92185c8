"""The plant's hand reader of trajectory_msgs/msg/JointTrajectory CDR
(``joint_trajectory_from_cdr``) against rclpy's ``deserialize_message``, on random messages and
edge cases (no names, no points, empty arrays, unicode names, many points), and malformed data.
"""

from __future__ import annotations

import random

from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from servo_backlash.nodes.joint_commands import joint_trajectory_from_cdr

NS = 1_000_000_000
ALPHABET = 'abcxyz_0123 éßΩ关节🤖'


def random_text(rng: random.Random, longest: int) -> str:
    return ''.join(rng.choice(ALPHABET) for _ in range(rng.randint(0, longest)))


def random_message(rng: random.Random, points: int | None = None) -> JointTrajectory:
    msg = JointTrajectory(joint_names=[random_text(rng, 12) for _ in range(rng.randint(0, 8))])
    msg.header.frame_id = random_text(rng, 9)
    msg.header.stamp.sec = rng.randint(-2**31, 2**31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, NS - 1)
    for _ in range(rng.randint(0, 6) if points is None else points):
        arrays = [[rng.uniform(-1e3, 1e3) for _ in range(rng.randint(0, 9))] for _ in range(4)]
        point = JointTrajectoryPoint(positions=arrays[0], velocities=arrays[1],
                                     accelerations=arrays[2], effort=arrays[3])
        point.time_from_start.sec = rng.randint(-2**31, 2**31 - 1)
        point.time_from_start.nanosec = rng.randint(0, 2**32 - 1)
        msg.points.append(point)
    return msg


def assert_read_as_rclpy(msg: JointTrajectory) -> None:
    data = serialize_message(msg)
    got = joint_trajectory_from_cdr(data)
    want = deserialize_message(data, JointTrajectory)
    assert got is not None
    assert got.stamp_ns == want.header.stamp.sec * NS + want.header.stamp.nanosec
    assert got.joint_names == tuple(want.joint_names)
    assert got.offsets_ns == tuple(p.time_from_start.sec * NS + p.time_from_start.nanosec
                                   for p in want.points)
    assert got.positions == tuple(tuple(p.positions) for p in want.points)
    assert got.derivative_counts == tuple(
        (len(p.velocities), len(p.accelerations), len(p.effort)) for p in want.points)


def test_random_messages_read_as_rclpy_reads_them() -> None:
    rng = random.Random(21)
    for _ in range(2000):
        assert_read_as_rclpy(random_message(rng))


def test_edge_messages_read_as_rclpy_reads_them() -> None:
    rng = random.Random(7)
    assert_read_as_rclpy(JointTrajectory())
    assert_read_as_rclpy(JointTrajectory(joint_names=['', 'ελβοου', '🤖'],
                                         points=[JointTrajectoryPoint()]))
    assert_read_as_rclpy(random_message(rng, points=3000))
    # Each odd length of a name before the doubles: every alignment of the arrays.
    for length in range(9):
        assert_read_as_rclpy(JointTrajectory(joint_names=['x' * length], points=[
            JointTrajectoryPoint(positions=[1.5], effort=[2.0])]))


def test_malformed_data_reads_as_none() -> None:
    data = serialize_message(random_message(random.Random(3), points=4))
    # rclpy's buffer runs past the message (bytes it leaves as they were): a cut there reads
    # the whole message; every cut into the message reads as None.
    whole = joint_trajectory_from_cdr(data)
    reads = [joint_trajectory_from_cdr(data[:end]) for end in range(len(data))]
    first = next(end for end, read in enumerate(reads) if read is not None)
    assert first > len(data) - 64
    assert not any(reads[:first]) and all(read == whole for read in reads[first:])
    assert joint_trajectory_from_cdr(b'\x07\x01\x00\x00' + data[4:]) is None
    # Little endian: stamp, frame_id '' (length 1: its NUL, padded), no names, then points.
    head = b'\x00\x01\x00\x00' + bytes(8) + b'\x01\x00\x00\x00\x00\x00\x00\x00' + bytes(4)
    assert joint_trajectory_from_cdr(head + bytes(4)) == joint_trajectory_from_cdr(
        serialize_message(JointTrajectory()))
    assert joint_trajectory_from_cdr(head + (2**31).to_bytes(4, 'little')) is None
    bad_name = bytearray(serialize_message(JointTrajectory(joint_names=['ab'])))
    bad_name[bad_name.index(b'ab')] = 0xFF  # not UTF-8
    assert joint_trajectory_from_cdr(bytes(bad_name)) is None
