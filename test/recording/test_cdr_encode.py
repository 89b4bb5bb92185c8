"""The fast DiagnosticStatus encoder against rclpy's serialiser and rosbags' reader."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys.store import Typestore

from servo_backlash.core.params import PlantParams
from servo_backlash.core.plant import Plant, PlantState
from servo_backlash.nodes import messages
from servo_backlash.recording.cdr_encode import encode_diagnostic_status

# ROS 2 strings are NUL-terminated UTF-8: any code point but NUL and the surrogates.
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=40)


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
    decoded = typestore.deserialize_cdr(ours, 'diagnostic_msgs/msg/DiagnosticStatus')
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
