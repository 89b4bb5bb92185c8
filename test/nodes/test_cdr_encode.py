"""The fast CDR encoders against rclpy's serialiser and rosbags' reader."""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore
from sensor_msgs.msg import JointState

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.nodes import messages
from servo_backlash.nodes.cdr_encode import encode_diagnostic_status, JointStateEncoder

# ROS 2 strings are NUL-terminated UTF-8: any code point but NUL and the surrogates.
TEXT = st.text(st.characters(exclude_categories=['Cs'], exclude_characters='\x00'),
               max_size=40)


@pytest.fixture(scope='module')
def typestore() -> Typestore:
    """rosbags' Jazzy message definitions: the independent CDR reader."""
    return get_typestore(Stores.ROS2_JAZZY)


def rclpy_status(level: int, name: str, message: str, hardware_id: str,
                 values: list[tuple[str, str]]) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes((level,)), name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=key, value=value) for key, value in values])


@settings(max_examples=200, deadline=None)
@given(level=st.integers(0, 255), name=TEXT, message=TEXT, hardware_id=TEXT,
       values=st.lists(st.tuples(TEXT, TEXT), max_size=6))
def test_encoding_equals_rclpy_and_reads_back_with_rosbags(
        typestore: Typestore, level: int, name: str, message: str, hardware_id: str,
        values: list[tuple[str, str]]) -> None:
    ours = encode_diagnostic_status(level, name, message, hardware_id, values)
    expected = rclpy_status(level, name, message, hardware_id, values)
    reference = bytes(serialize_message(expected))
    assert len(ours) == len(reference)
    assert deserialize_message(ours, DiagnosticStatus) == expected
    decoded: Any = typestore.deserialize_cdr(ours, 'diagnostic_msgs/msg/DiagnosticStatus')
    assert (decoded.level % 256, decoded.name, decoded.message, decoded.hardware_id) == (
        level, name, message, hardware_id)  # rosbags reads ``byte`` as int8
    assert [(kv.key, kv.value) for kv in decoded.values] == values


@pytest.mark.parametrize('kind_of_run', ['step', 'reversals'])
def test_event_bytes_equal_the_event_message(kind_of_run: str) -> None:
    plant = Plant(PlantParams(4.0, 1.0, 2.5, 1.0), PlantState())
    plant.set_input(10.0)
    plant.advance(3.0)
    if kind_of_run == 'reversals':
        for k in range(20):
            plant.advance(3.0 + 1e-4 * (k + 1))
            plant.set_input(900.0 if k % 2 else -900.0)
    events = plant.pop_events()
    assert len(events) > 3
    for event in events:
        raw = messages.event_cdr(event, 1_700_000_000_123_456_789)
        status = messages.event_status(event, 1_700_000_000_123_456_789)
        assert deserialize_message(raw, DiagnosticStatus) == status
        assert messages.event_from_status(deserialize_message(raw, DiagnosticStatus)) == event


NAME = st.text(st.characters(exclude_categories=['Cs'], exclude_characters='\x00'),
               min_size=1, max_size=12)
FLOAT = st.floats(allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(names=st.lists(NAME, min_size=1, max_size=4), frame_id=TEXT,
       sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 999_999_999),
       data=st.data())
def test_joint_state_encoding_equals_rclpy_and_reads_back_with_rosbags(
        typestore: Typestore, names: list[str], frame_id: str, sec: int, nanosec: int,
        data: st.DataObject) -> None:
    n = len(names)
    arrays = [data.draw(st.lists(FLOAT, min_size=n, max_size=n)) for _ in range(3)]
    ours = JointStateEncoder(names, frame_id).encode(sec, nanosec, *arrays)
    expected = JointState(name=names, position=arrays[0], velocity=arrays[1], effort=arrays[2])
    expected.header.frame_id = frame_id
    expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nanosec
    assert len(ours) == len(bytes(serialize_message(expected)))
    assert deserialize_message(ours, JointState) == expected
    decoded: Any = typestore.deserialize_cdr(ours, 'sensor_msgs/msg/JointState')
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (sec, nanosec)
    assert (decoded.header.frame_id, decoded.name) == (frame_id, names)
    for got, want in zip((decoded.position, decoded.velocity, decoded.effort), arrays,
                         strict=True):
        assert got.tolist() == want


def test_joint_state_arrays_must_match_the_names() -> None:
    with pytest.raises(ValueError, match='must have 2, 2 and 2 values'):
        JointStateEncoder(['motor', 'load']).encode(0, 0, (1.0,), (1.0, 2.0), (1.0, 2.0))


@settings(max_examples=100, deadline=None)
@given(names=st.lists(NAME, min_size=1, max_size=4), frame_id=TEXT,
       sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 999_999_999),
       data=st.data())
def test_position_only_joint_states_read_back_with_rclpy_and_rosbags(
        typestore: Typestore, names: list[str], frame_id: str, sec: int, nanosec: int,
        data: st.DataObject) -> None:
    """A position-only encoder's message (velocity and effort empty). rclpy's own serialiser
    appends 8 bytes that rosbags refuses ('CDR message size mismatch'); ours is read by both."""
    position = data.draw(st.lists(FLOAT, min_size=len(names), max_size=len(names)))
    ours = JointStateEncoder(names, frame_id, positions_only=True).encode(
        sec, nanosec, position, (), ())
    expected = JointState(name=names, position=position)
    expected.header.frame_id = frame_id
    expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nanosec
    assert deserialize_message(ours, JointState) == expected
    decoded: Any = typestore.deserialize_cdr(ours, 'sensor_msgs/msg/JointState')
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (sec, nanosec)
    assert (decoded.header.frame_id, decoded.name) == (frame_id, names)
    assert decoded.position.tolist() == position
    assert decoded.velocity.size == 0 and decoded.effort.size == 0
