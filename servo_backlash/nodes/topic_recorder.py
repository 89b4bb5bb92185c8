"""The analysis node's recorder: the topics of ``record_topics`` to MCAP, as received.

``TopicRecorder`` opens one ``McapRecorder`` and subscribes to each topic once its type is known
(the node's own subscription, the ROS graph, or this package's names; retried at 1 Hz of steady
time), writing every message's CDR stamped with the node's clock, as rosbag2 does. An existing
file stops the start-up; a failed write stops the recording only (the error goes to
/diagnostics): docs/ros-interface.md#recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import suppress
from datetime import datetime
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from servo_backlash.nodes.raw_subscriptions import qos_for, RawSubscriptions
from servo_backlash.nodes.runner import StartupError
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.qos import qos_yaml_from_rclpy
from servo_backlash.recording.writer import McapRecorder

__all__ = ['KNOWN_TYPES', 'TopicRecorder', 'check_file_name']

# Types of the topics this package knows; others are looked up in the ROS graph.
KNOWN_TYPES = {
    'input_angle': 'std_msgs/msg/Float64', 'joint_states': 'sensor_msgs/msg/JointState',
    'events': 'diagnostic_msgs/msg/DiagnosticStatus',
    'plant_description': 'diagnostic_msgs/msg/DiagnosticStatus',
    'half_cycle': 'sensor_msgs/msg/JointState', 'decrement': 'std_msgs/msg/Float64',
    'half_period': 'std_msgs/msg/Float64', 'predictions': 'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray', 'clock': 'rosgraph_msgs/msg/Clock',
}


def check_file_name(name: str) -> str | None:
    """Why ``name`` cannot be a recording's file name inside output_dir, or None: a plain
    name (no directory part, not '.' or '..'), so that nothing is written elsewhere."""
    if name in ('.', '..') or '/' in name or '\\' in name or '\0' in name:
        return (f'file_name must be a plain file name inside output_dir (no directory, '
                f'no "..", no "/"), got {name!r}')
    return None


def _check_topic_names(node: Node, names: Sequence[str]) -> None:
    for name in names:
        try:
            node.resolve_topic_name(str(name))
        except Exception as error:  # noqa: BLE001 - rclpy's RCLError: rcl's reason
            detail = str(error).split(', at ')[0].removeprefix('failed to resolve name: ')
            raise StartupError(
                f'record_topics: {name!r} is not a valid topic name: {detail}') from None


class TopicRecorder:
    """The analysis ``node``'s recording, by its parameters ``values``; without ``record`` it
    records nothing. ``subscriptions``, the node's raw ones, hand their messages to ``write``."""

    def __init__(self, node: Node, values: dict[str, Any],
                 subscriptions: RawSubscriptions) -> None:
        self._node, self._subscriptions = node, subscriptions
        self._topics = [str(name) for name in values['record_topics']]
        _check_topic_names(node, self._topics)
        self.error = ''  # why the recording stopped (or never started)
        self.count = 0  # messages recorded
        self._recorded: set[str] = set()
        self._mcap = self._open(values) if values['record'] else None

    @property
    def active(self) -> bool:
        return self._mcap is not None

    @property
    def files(self) -> list[Path]:
        return self._mcap.files if self._mcap is not None else []

    def _open(self, values: dict[str, Any]) -> McapRecorder | None:
        """The recorder; None (the error on /diagnostics) when the directory cannot be
        written. An existing file stops the start-up."""
        directory = Path(str(values['output_dir'])).expanduser()
        name = str(values['file_name']) or datetime.now().strftime('servo_%Y%m%d_%H%M%S.mcap')
        size, duration = int(values['max_file_size']), float(values['max_file_duration'])
        path = directory / name
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            self._cannot_record(path, error)
            return None
        try:
            recorder = McapRecorder(
                path, flush_interval=float(values['flush_interval']),
                max_bytes=size or None, max_seconds=duration or None, background_flush=True)
        except FileExistsError:
            raise StartupError(
                f'{path} exists; a recording is never overwritten '
                '(choose another file_name)') from None
        except ValueError as error:
            raise StartupError(f'cannot record to {path}: {error}') from None
        except (OSError, RecordingError) as error:
            self._cannot_record(path, error)
            return None
        self._node.get_logger().info(f'recording to {path}')
        return recorder

    def _cannot_record(self, path: Path, error: Exception) -> None:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error)
        self.error = f'cannot record to {path}: {reason}'
        self._node.get_logger().error(f'{self.error} (analysis goes on without recording)')

    def start(self) -> None:
        """Subscribe to the recorded topics (after the node's own subscriptions, whose types
        they take) and flush on the steady clock."""
        if self._mcap is None:
            return
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._subscribe_recorded()
        self._node.create_timer(1.0, self._subscribe_recorded, clock=steady)
        self._node.create_timer(0.25, self._flush, clock=steady)

    def discard(self) -> None:
        """A failed start-up leaves no file behind."""
        if self._mcap is not None:
            self._mcap.discard()

    def _subscribe_recorded(self) -> None:
        """Record the topics of record_topics whose type is known (retried at 1 Hz)."""
        graph = dict(self._node.get_topic_names_and_types())
        for name in self._topics:
            topic = self._node.resolve_topic_name(name)
            if topic in self._recorded or self._mcap is None:
                continue
            types = graph.get(topic) or []
            msgtype = self._subscriptions.type_of(topic) or (
                types[0] if types else KNOWN_TYPES.get(topic.rsplit('/', 1)[-1]))
            if msgtype is None:
                continue
            self._recorded.add(topic)
            try:
                self._mcap.add_channel(topic, msgtype, qos_yaml_from_rclpy(qos_for(topic)))
            except RecordingError as error:
                self._failed(error)
                return
            except (KeyError, ValueError, OSError) as error:  # no definition for that type
                self._node.get_logger().warning(f'cannot record {topic} ({msgtype}): {error}')
                continue
            self._subscriptions.subscribe(topic, msgtype)

    def write(self, topic: str, data: bytes) -> None:
        """One message of ``topic`` (CDR), if recorded, at the node's current time."""
        if self._mcap is not None and topic in self._recorded:
            try:
                self._mcap.write(topic, data, self._log_time_ns())
                self.count += 1
            except RecordingError as error:
                self._failed(error)

    def _log_time_ns(self) -> int:
        """The receive time recorded: the node's clock, as rosbag2 records it (with
        use_sim_time: sim time, 0 until the first /clock message, so the file's log times
        stay in the order of the messages' own clock)."""
        return max(0, int(self._node.get_clock().now().nanoseconds))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        if self._mcap is None:
            return
        try:
            self._mcap.add_metadata(name, data)
        except RecordingError as error:
            self._failed(error)

    def _flush(self) -> None:
        if self._mcap is not None:
            try:
                self._mcap.flush_if_due()
            except RecordingError as error:
                self._failed(error)

    def _failed(self, error: RecordingError) -> None:
        self.error = str(error)
        self._node.get_logger().error(f'recording stopped: {error} (analysis goes on)')
        recorder, self._mcap = self._mcap, None
        if recorder is not None:
            with suppress(Exception):  # the recorder already reported its failure
                recorder.close()

    def finish(self) -> list[Path]:
        """Finish the MCAP file(s) (summary, index); idempotent. Returns the files."""
        if self._mcap is None:
            return []
        try:
            return self._mcap.finish()
        except RecordingError as error:
            self._failed(error)
            return []
