"""``read_series``: the servo's angles and input from a recording, as numpy arrays.

Log times count from the log time of the file's earliest message (any topic), so an analysis
starts at 0 whatever the clock. Truncated and damaged files are read as far as they are
readable (mcap_scan.py) and give ``truncated=True``; one that is empty or not MCAP raises
RecordingError.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from servo_backlash.recording.cdr import (
    decode_float64,
    decode_joint_states,
    record_fields,
    status_records,
)
from servo_backlash.recording.errors import condition_note, RecordingError
from servo_backlash.recording.mcap_scan import ChannelInfo, Progress, scan, ScanResult
from servo_backlash.recording.schemas import canonical_type

__all__ = ['RecordedSeries', 'read_series', 'resolve_topic', 'frozen', 'JOINT_STATE', 'FLOAT64']

JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT64 = 'std_msgs/msg/Float64'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
FloatArray = NDArray[np.float64]
Int64Array = NDArray[np.int64]


@dataclass(frozen=True)
class RecordedSeries:
    """The angle and input series of one recording (arrays are read-only).

    Attributes:
        path: the file read.
        time_origin_ns: log time [ns since the epoch] that all log times count from.
        stamp_origin_ns: first JointState header stamp [ns] (0 for Float64 sources).
        log_time: [s] receive time of each angle sample.
        sample_time: [s] header stamp of each sample since stamp_origin_ns (NaN: no stamp).
        motor_angle: θm [rad], the motor shaft angle.
        load_angle: θo [rad], the output (load) angle after the backlash.
        motor_velocity: θm' [rad/s] where the JointState carries velocities, else None
            (NaN for the samples of messages without a velocity array).
        load_velocity: θo' [rad/s], likewise.
        input_time: [s] log time of each input sample.
        input_value: θi [rad], the commanded input angle.
        motor_topic, load_topic, input_topic: the topics used (input None if absent).
        topics: (topic, message type) of every channel in the file, sorted.
        message_counts: messages read per topic (all topics).
        metadata: the file's Metadata records, by name.
        truncated: the file is truncated or damaged; what was readable is here.
        problems: why (``errors.condition`` tells truncated from damaged).
        status_records: per DiagnosticStatus topic, (log time [ns], CDR bytes) of each
            message in file order (only with ``statuses=True``).
    """

    path: str
    time_origin_ns: int
    stamp_origin_ns: int
    log_time: FloatArray
    sample_time: FloatArray
    motor_angle: FloatArray
    load_angle: FloatArray
    motor_velocity: FloatArray | None
    load_velocity: FloatArray | None
    input_time: FloatArray
    input_value: FloatArray
    motor_topic: str
    load_topic: str
    input_topic: str | None
    topics: tuple[tuple[str, str], ...]
    message_counts: Mapping[str, int]
    metadata: Mapping[str, Mapping[str, str]]
    truncated: bool
    problems: tuple[str, ...]
    status_records: Mapping[str, tuple[tuple[int, bytes], ...]] = field(
        default_factory=dict)


class _Parts:
    """Decoded batches of one topic, in file order."""

    def __init__(self) -> None:
        self.log_ns: list[Int64Array] = []
        self.stamp_ns: list[Int64Array] = []
        self.values: list[FloatArray] = []
        self.velocity: list[FloatArray] = []
        self.error: RecordingError | None = None


class _Sink:
    def __init__(self, joint_names: Sequence[str | None], want_joints: bool,
                 statuses: bool = False) -> None:
        self.joint_names = tuple(name for name in joint_names if name is not None)
        self.columns = [k for k, name in enumerate(joint_names) if name is not None]
        self.want_joints = want_joints
        self.statuses = statuses
        self.parts: dict[str, _Parts] = {}
        self.status: dict[str, list[tuple[int, bytes]]] = {}

    def __call__(self, info: ChannelInfo, buffer: NDArray[np.uint8],
                 offsets: Int64Array) -> None:
        msgtype = _msgtype(info)
        if info.message_encoding != 'cdr':
            return
        if msgtype == STATUS and self.statuses:
            self.status.setdefault(info.topic, []).extend(status_records(buffer, offsets))
            return
        if msgtype not in (JOINT_STATE, FLOAT64):
            return
        if msgtype == JOINT_STATE and not self.want_joints:
            return
        parts = self.parts.setdefault(info.topic, _Parts())
        if parts.error is not None:
            return
        log_ns, starts, sizes = record_fields(buffer, offsets)
        try:
            if msgtype == FLOAT64:
                parts.values.append(decode_float64(buffer, starts, sizes, info.topic))
            else:
                batch = decode_joint_states(buffer, starts, sizes, self.joint_names,
                                            info.topic)
                parts.stamp_ns.append(batch.stamp_ns)
                parts.values.append(self._widen(batch.position))
                parts.velocity.append(self._widen(batch.velocity))
        except RecordingError as error:
            parts.error = error
            return
        parts.log_ns.append(log_ns)

    def _widen(self, values: FloatArray) -> FloatArray:
        """(messages, 2) motor/load columns, NaN for a joint not recorded."""
        if len(self.columns) == 2:
            return values
        out = np.full((values.shape[0], 2), np.nan)
        out[:, self.columns] = values
        return out


def _msgtype(info: ChannelInfo) -> str:
    try:
        return canonical_type(info.schema_name)
    except RecordingError:
        return info.schema_name


def resolve_topic(requested: str, present: Mapping[str, str]) -> str | None:
    """The topic of ``present`` that ``requested`` names, None if none; ambiguity raises.

    Exact match first, then equal up to a leading '/', then (for a relative name) the
    unique topic ending in '/' + name.
    """
    if requested in present:
        return requested
    bare = requested.lstrip('/')
    same = [topic for topic in present if topic.lstrip('/') == bare]
    if len(same) == 1:
        return same[0]
    if not requested.startswith('/'):
        same = [topic for topic in present if topic.endswith('/' + bare)]
    if len(same) > 1:
        raise RecordingError(
            f'topic {requested!r} is ambiguous: {", ".join(sorted(same))}; name one')
    return same[0] if same else None


def _listing(present: Mapping[str, str], result: ScanResult) -> str:
    topics = ', '.join(f'{t} ({m})' for t, m in sorted(present.items())) or 'none'
    note = f' ({condition_note(result.problems)})' if not result.complete else ''
    return f'topics present: {topics}{note}'


def _pick(requested: str, present: Mapping[str, str], msgtype: str, result: ScanResult,
          required: bool) -> str | None:
    topic = resolve_topic(requested, present)
    if topic is None:
        if not required:
            return None
        raise RecordingError(f'topic {requested!r} not found; {_listing(present, result)}')
    if present[topic] != msgtype:
        raise RecordingError(f'topic {topic} has type {present[topic]}, expected {msgtype}')
    return topic


def _need(requested: str, present: Mapping[str, str], msgtype: str,
          result: ScanResult) -> str:
    topic = _pick(requested, present, msgtype, result, required=True)
    assert topic is not None
    return topic


def _joined(parts: _Parts | None) -> tuple[Int64Array, _Parts]:
    if parts is None:
        return np.empty(0, dtype=np.int64), _Parts()
    if parts.error is not None:
        raise parts.error
    log_ns = np.concatenate(parts.log_ns) if parts.log_ns else np.empty(0, dtype=np.int64)
    return log_ns, parts


def _cat(chunks: list[NDArray[np.float64]], columns: int) -> FloatArray:
    if not chunks:
        return np.empty((0, columns) if columns else 0, dtype=np.float64)
    return np.concatenate(chunks)


def frozen(array: NDArray[Any]) -> FloatArray:
    """``array`` as contiguous float64 (itself when it is already), made read-only."""
    out = np.ascontiguousarray(array, dtype=np.float64)
    out.flags.writeable = False
    return out


def read_series(
    path: str | os.PathLike[str],
    *,
    joint_topic: str | None = None,
    joint_names: Sequence[str | None] = ('motor', 'load'),
    motor_topic: str | None = None,
    load_topic: str | None = None,
    input_topic: str | None = None,
    start: float | None = None,
    end: float | None = None,
    progress: Progress | None = None,
    statuses: bool = False,
) -> RecordedSeries:
    """Read the motor and load angles and the input of one MCAP recording.

    ``joint_topic`` (default ``joint_states``) and ``input_topic`` (default ``input_angle``)
    also match one namespaced topic (``/servo/joint_states``); an absent *default* input topic
    leaves the input empty, any other missing, ambiguous or wrongly typed topic is a
    RecordingError listing what the file holds. ``joint_names``: the (motor, load) joint names
    in the JointState (None: not recorded, NaN angles). ``motor_topic`` with ``load_topic``
    (std_msgs/Float64 each) replace the JointState, paired in log-time order (the longer one
    cut; ``sample_time`` NaN). ``start``/``end``: log times in [start, end) [s].
    ``statuses``: keep every DiagnosticStatus message's CDR (``status_records``).
    ``progress(done, total)`` is called with byte counts as the file is read.
    """
    if len(joint_names) != 2 or all(name is None for name in joint_names):
        raise ValueError(f'joint_names must be (motor, load), at least one named, got '
                         f'{tuple(joint_names)!r}')
    separate = motor_topic is not None or load_topic is not None
    if separate and (motor_topic is None or load_topic is None or joint_topic is not None):
        raise ValueError('give motor_topic and load_topic together, without joint_topic')
    sink = _Sink(joint_names, want_joints=not separate, statuses=statuses)
    result = scan(path, sink, progress)
    present = {info.topic: _msgtype(info) for info in result.channels.values()}
    origin = result.first_log_ns or 0
    window = _Window(origin, start, end)
    if motor_topic is not None and load_topic is not None:
        motor_name = _need(motor_topic, present, FLOAT64, result)
        load_name = _need(load_topic, present, FLOAT64, result)
    else:
        motor_name = load_name = _need(joint_topic or 'joint_states', present, JOINT_STATE,
                                       result)
    input_name = _pick(input_topic or 'input_angle', present, FLOAT64, result,
                       required=input_topic is not None)
    angles = (_separate_angles(sink, motor_name, load_name, window) if separate
              else _joint_angles(sink, motor_name, window))
    input_time, input_value = _scalar(sink, input_name, window)
    counts: dict[str, int] = {}
    for channel_id, count in result.message_counts.items():
        info = result.channels.get(channel_id)
        if info is not None:
            counts[info.topic] = counts.get(info.topic, 0) + count
    return RecordedSeries(
        path=str(Path(path)), time_origin_ns=origin, stamp_origin_ns=angles.stamp_origin,
        log_time=angles.log_time, sample_time=angles.sample_time,
        motor_angle=angles.motor, load_angle=angles.load,
        motor_velocity=None if angles.velocity is None else frozen(angles.velocity[:, 0]),
        load_velocity=None if angles.velocity is None else frozen(angles.velocity[:, 1]),
        input_time=input_time, input_value=input_value, motor_topic=motor_name,
        load_topic=load_name, input_topic=input_name,
        topics=tuple(sorted(present.items())), message_counts=counts,
        metadata=result.metadata, truncated=not result.complete,
        problems=tuple(result.problems),
        status_records={topic: tuple(kept) for topic, kept in sink.status.items()})


class _Window:
    """Sorting by log time and the [start, end) selection on the relative axis."""

    def __init__(self, origin: int, start: float | None, end: float | None) -> None:
        self.origin = origin
        self.low = None if start is None else origin + int(round(start * 1e9))
        self.high = None if end is None else origin + int(round(end * 1e9))

    def select(self, log_ns: Int64Array) -> NDArray[np.intp]:
        order = np.argsort(log_ns, kind='stable')
        keep = np.ones(order.size, dtype=bool)
        if self.low is not None:
            keep &= log_ns[order] >= self.low
        if self.high is not None:
            keep &= log_ns[order] < self.high
        return order[keep]

    def seconds(self, log_ns: Int64Array) -> FloatArray:
        return frozen((log_ns - self.origin) / 1e9)


@dataclass(frozen=True)
class _Angles:
    log_time: FloatArray
    sample_time: FloatArray
    stamp_origin: int
    motor: FloatArray
    load: FloatArray
    velocity: FloatArray | None  # (samples, 2): motor, load


def _joint_angles(sink: _Sink, topic: str, window: _Window) -> _Angles:
    log_ns, parts = _joined(sink.parts.get(topic))
    rows = window.select(log_ns)
    position = _cat(parts.values, 2)[rows]
    velocity = _cat(parts.velocity, 2)[rows]
    stamps = (np.concatenate(parts.stamp_ns) if parts.stamp_ns
              else np.empty(0, dtype=np.int64))[rows]
    stamp_origin = int(stamps[0]) if stamps.size else 0
    has_velocity = bool(velocity.size) and not np.all(np.isnan(velocity))
    return _Angles(window.seconds(log_ns[rows]), frozen((stamps - stamp_origin) / 1e9),
                   stamp_origin, frozen(position[:, 0]), frozen(position[:, 1]),
                   velocity if has_velocity else None)


def _scalar(sink: _Sink, topic: str | None, window: _Window) -> tuple[FloatArray, FloatArray]:
    if topic is None:
        return frozen(np.empty(0)), frozen(np.empty(0))
    log_ns, parts = _joined(sink.parts.get(topic))
    rows = window.select(log_ns)
    return window.seconds(log_ns[rows]), frozen(_cat(parts.values, 0)[rows])


def _separate_angles(sink: _Sink, motor_topic: str, load_topic: str,
                     window: _Window) -> _Angles:
    motor_time, motor = _scalar(sink, motor_topic, window)
    _, load = _scalar(sink, load_topic, window)
    count = min(motor.size, load.size)
    return _Angles(motor_time[:count], frozen(np.full(count, np.nan)), 0,
                   frozen(motor[:count]), frozen(load[:count]), None)
