"""The plant's exact events and descriptions, as key/value records and from MCAP files.

The plant publishes each core event as a ``diagnostic_msgs/DiagnosticStatus`` whose ``name``
is the event kind and whose values are key/value strings (floats in ``repr`` form), and its
model as a latched ``plant_description`` of the same type. The functions here turn those
key/value records back into core objects without rclpy (``nodes/messages.py`` uses them for
live messages, the replay command for recorded ones).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
import os
from typing import Any

from servo_backlash.core.params import PlantParams
from servo_backlash.core.plant import Coupling, Event, EventKind, MotorMode, PlantState

__all__ = [
    'event_from_values', 'description_from_values', 'PlantDescription', 'RecordedEvents',
    'read_events', 'events_from_records',
]


def event_from_values(kind: str, values: Mapping[str, str]) -> Event:
    """The core Event of an events record (KeyError/ValueError if malformed)."""
    time = float(values['time'])
    state = PlantState(
        time, float(values['motor_angle']), float(values['motor_velocity']),
        float(values['load_angle']), float(values['input_angle']),
        MotorMode(values['motor_mode']), Coupling(values['coupling']))
    return Event(time, EventKind(kind), state)


@dataclass(frozen=True)
class PlantDescription:
    """The plant's model and time origin (its core t = 0 as a ROS stamp)."""

    params: PlantParams
    time_origin_ns: int
    parameter_set: int
    input_limit: float | None = None  # [rad] the largest |θi| the plant takes, if stated


def description_from_values(values: Mapping[str, str]) -> PlantDescription:
    params = PlantParams(
        float(values['velocity_constant']), float(values['motor_time_constant']),
        float(values['coulomb_friction']), float(values['backlash_half_width']))
    limit = values.get('input_limit')
    return PlantDescription(
        params, int(values['time_origin_ns']), int(values['parameter_set']),
        None if limit is None else float(limit))


@dataclass(frozen=True)
class RecordedEvents:
    """Events and descriptions of one recording, each with its log time [ns].

    ``truncated``: reading stopped at a damaged or unfinished part of the file.
    """

    events: tuple[tuple[int, Event], ...]
    descriptions: tuple[tuple[int, PlantDescription], ...]
    truncated: bool


def _pairs(msg: Any) -> dict[str, str]:
    return {str(item.key): str(item.value) for item in msg.values}


def _decoded(path: str | os.PathLike[str], topics: set[str]) -> Iterator[tuple[str, int, Any]]:
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, 'rb') as stream:
        reader = NonSeekingReader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=sorted(topics), log_time_order=False):
            yield channel.topic, message.log_time, decoded


def read_events(
        path: str | os.PathLike[str], events_topic: str | None, description_topic: str | None,
) -> RecordedEvents:
    """Read the events and plant descriptions of a recording (streaming: a file without
    summary or cut short is read up to the damage)."""
    events: list[tuple[int, Event]] = []
    descriptions: list[tuple[int, PlantDescription]] = []
    topics = ({events_topic} if events_topic else set()) | (
        {description_topic} if description_topic else set())
    truncated = False
    try:
        for topic, log_ns, msg in _decoded(path, topics):
            try:
                if events_topic is not None and topic == events_topic:
                    events.append((log_ns, event_from_values(str(msg.name), _pairs(msg))))
                else:
                    descriptions.append((log_ns, description_from_values(_pairs(msg))))
            except (AttributeError, KeyError, ValueError):
                truncated = True  # a record we cannot use: skip it
    except Exception:  # noqa: BLE001 - any damage ends the stream; what was read stays
        truncated = True
    return RecordedEvents(tuple(events), tuple(descriptions), truncated)


def events_from_records(
        events: Sequence[tuple[int, bytes]], descriptions: Sequence[tuple[int, bytes]],
) -> RecordedEvents:
    """The events and descriptions of raw DiagnosticStatus records (log time [ns], CDR),
    as ``read_series(..., statuses=True)`` keeps them; a record that does not decode is
    skipped and marks the result truncated."""
    from servo_backlash.recording.cdr import decode_status
    from servo_backlash.recording.errors import RecordingError

    truncated = False
    found: list[tuple[int, Event]] = []
    described: list[tuple[int, PlantDescription]] = []
    for records, into_events in ((events, True), (descriptions, False)):
        for log_ns, data in records:
            try:
                name, values = decode_status(data, 'DiagnosticStatus')
                if into_events:
                    found.append((log_ns, event_from_values(name, values)))
                else:
                    described.append((log_ns, description_from_values(values)))
            except (RecordingError, KeyError, ValueError):
                truncated = True
    return RecordedEvents(tuple(found), tuple(described), truncated)
