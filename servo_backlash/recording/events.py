"""The plant's exact events and descriptions, as key/value records and from MCAP files.

The plant publishes each core event, and its model as the latched ``plant_description``, as a
``diagnostic_msgs/DiagnosticStatus`` of key/value strings (docs/ros-interface.md#plant_node).
The functions here turn those records back into core objects without rclpy (for the live
messages in ``nodes/messages.py``, for recorded ones in the recording library).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
import os
from typing import TYPE_CHECKING

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Coupling, Event, EventKind, MotorMode, PlantState
from servo_backlash.core.model.trajectory import TRAJECTORY_KIND

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from servo_backlash.recording.mcap_scan import ChannelInfo

__all__ = [
    'event_from_values', 'description_from_values', 'PlantDescription', 'RecordedEvents',
    'read_events', 'events_from_records', 'event_origin_ns',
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
    input_angle: float | None = None  # [rad] θi when the description was published, if stated
    parameter_time: float | None = None  # [s] core time since which the set is in force
    joint: str | None = None  # the joint described (a plant with joints), None: single servo


def description_from_values(values: Mapping[str, str]) -> PlantDescription:
    params = PlantParams(
        float(values['velocity_constant']), float(values['motor_time_constant']),
        float(values['coulomb_friction']), float(values['backlash_half_width']),
        float(values.get('input_offset', 0.0)))  # (descriptions before θ_d: 0)
    limit, angle, since = (None if values.get(key) is None else float(values[key])
                           for key in ('input_limit', 'input_angle', 'parameter_time'))
    return PlantDescription(params, int(values['time_origin_ns']), int(values['parameter_set']),
                            limit, angle, since, values.get('joint'))


def event_origin_ns(event: Event, values: Mapping[str, str]) -> int | None:
    """The time origin [ns] of an events record: its ``stamp_ns`` less its core time (the
    plant stamps each event at origin + round(time * 1e9)); None without ``stamp_ns``."""
    stamp = values.get('stamp_ns')
    return None if stamp is None else int(stamp) - round(event.time * 1_000_000_000)


@dataclass(frozen=True)
class RecordedEvents:
    """Events and descriptions of one recording, each with its log time [ns].

    ``truncated``: reading stopped at a damaged or unfinished part of the file.
    ``origins``: each event's own time origin [ns] (``event_origin_ns``; None for a record
    without ``stamp_ns``), in the order of ``events``.
    ``joints``: each event's joint (None: the single servo's), in the order of ``events``.
    ``trajectories``: the plant's ``trajectory`` records (log time, key/values), which are
    not core events (``servo_backlash.core.model.trajectory.applied_inputs`` reads them).
    """

    events: tuple[tuple[int, Event], ...]
    descriptions: tuple[tuple[int, PlantDescription], ...]
    truncated: bool
    origins: tuple[int | None, ...] = ()
    joints: tuple[str | None, ...] = ()
    trajectories: tuple[tuple[int, dict[str, str]], ...] = ()

    def of_joint(self, joint: str | None) -> RecordedEvents:
        """The events and descriptions of one joint (None: the single servo's)."""
        joints = self.joints or (None,) * len(self.events)
        keep = [index for index, name in enumerate(joints) if name == joint]
        return RecordedEvents(
            tuple(self.events[i] for i in keep),
            tuple(item for item in self.descriptions if item[1].joint == joint),
            self.truncated, tuple(self.origins[i] for i in keep) if self.origins else (),
            tuple(joints[i] for i in keep),
            tuple(item for item in self.trajectories if item[1].get('joint') == joint))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints named by the descriptions and events, in order of appearance."""
        names = [d.joint for _, d in self.descriptions] + list(self.joints)
        return tuple(dict.fromkeys(name for name in names if name is not None))


def read_events(
        path: str | os.PathLike[str], events_topic: str | None, description_topic: str | None,
) -> RecordedEvents:
    """Read the events and plant descriptions of a recording in one scan (mcap_scan: a file
    without summary or cut short is read up to the damage, and counts as truncated)."""
    from servo_backlash.recording.cdr import status_records
    from servo_backlash.recording.mcap_scan import scan

    kept: dict[str, list[tuple[int, bytes]]] = {
        topic: [] for topic in (events_topic, description_topic) if topic is not None}

    def sink(info: ChannelInfo, buffer: NDArray[np.uint8], offsets: NDArray[np.int64]
             ) -> None:
        if info.topic in kept:
            kept[info.topic].extend(status_records(buffer, offsets))

    result = scan(path, sink)
    recorded = events_from_records(kept.get(events_topic or '', []),
                                   kept.get(description_topic or '', []))
    return replace(recorded, truncated=recorded.truncated or not result.complete)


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
    origins: list[int | None] = []
    joints: list[str | None] = []
    trajectories: list[tuple[int, dict[str, str]]] = []
    described: list[tuple[int, PlantDescription]] = []
    for records, into_events in ((events, True), (descriptions, False)):
        for log_ns, data in records:
            try:
                name, values = decode_status(data, 'DiagnosticStatus')
                if into_events and name == TRAJECTORY_KIND:
                    trajectories.append((log_ns, dict(values)))
                elif into_events:
                    event = event_from_values(name, values)
                    origin = event_origin_ns(event, values)
                    found.append((log_ns, event))
                    origins.append(origin)
                    joints.append(values.get('joint'))
                else:
                    described.append((log_ns, description_from_values(values)))
            except (RecordingError, KeyError, ValueError):
                truncated = True
    return RecordedEvents(tuple(found), tuple(described), truncated, tuple(origins),
                          tuple(joints), tuple(trajectories))
