"""read_series: topic discovery, decoding corner cases, damaged files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import ChunkIndex, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
import numpy as np
import pytest
from recording_samples import (
    float64_cdr,
    INPUT_EVERY,
    input_value,
    joint_state_cdr,
    load_angle,
    load_velocity,
    log_time_ns,
    motor_angle,
    motor_velocity,
    PERIOD_NS,
    Standard,
)
from rosbags.typesys.store import Typestore

from servo_backlash.recording import read_series
from servo_backlash.recording.errors import condition, RecordingError
from servo_backlash.recording.schemas import message_definition
from servo_backlash.recording.writer import McapRecorder

SAMPLES = 600


@pytest.fixture
def recording(tmp_path: Path, write_standard: Callable[..., Standard]) -> Standard:
    return write_standard(tmp_path / 'std.mcap', SAMPLES, chunk_size=4_000)


def _expected(count: int) -> dict[str, list[float]]:
    return {'motor': [motor_angle(i) for i in range(count)],
            'load': [load_angle(i) for i in range(count)]}


def test_defaults_find_namespaced_topics(recording: Standard) -> None:
    series = read_series(recording.path)
    assert (series.motor_topic, series.input_topic) == ('/servo/joint_states',
                                                        '/servo/input_angle')
    expected = _expected(SAMPLES)
    np.testing.assert_array_equal(series.motor_angle, expected['motor'])
    np.testing.assert_array_equal(series.load_angle, expected['load'])
    assert series.motor_velocity is not None and series.load_velocity is not None
    np.testing.assert_array_equal(series.motor_velocity,
                                  [motor_velocity(i) for i in range(SAMPLES)])
    np.testing.assert_array_equal(series.load_velocity,
                                  [load_velocity(i) for i in range(SAMPLES)])
    assert series.time_origin_ns == log_time_ns(0)
    np.testing.assert_array_equal(series.log_time, np.arange(SAMPLES) * PERIOD_NS / 1e9)
    np.testing.assert_array_equal(series.sample_time, np.arange(SAMPLES) * PERIOD_NS / 1e9)
    inputs = range(0, SAMPLES, INPUT_EVERY)
    np.testing.assert_array_equal(series.input_value, [input_value(i) for i in inputs])
    np.testing.assert_array_equal(series.input_time,
                                  [(i * PERIOD_NS + 1000) / 1e9 for i in inputs])
    assert series.topics == (('/servo/input_angle', 'std_msgs/msg/Float64'),
                             ('/servo/joint_states', 'sensor_msgs/msg/JointState'))
    assert not series.truncated and series.problems == ()
    assert not series.motor_angle.flags.writeable


def test_time_window(recording: Standard) -> None:
    series = read_series(recording.path, start=0.1, end=0.5)
    indices = [i for i in range(SAMPLES) if 0.1 <= i * PERIOD_NS / 1e9 < 0.5]
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in indices])
    inputs = [i for i in range(0, SAMPLES, INPUT_EVERY)
              if 0.1 <= (i * PERIOD_NS + 1000) / 1e9 < 0.5]
    np.testing.assert_array_equal(series.input_value, [input_value(i) for i in inputs])
    assert series.log_time[0] == indices[0] * PERIOD_NS / 1e9


def test_progress_reports_bytes(recording: Standard) -> None:
    calls: list[tuple[int, int]] = []
    read_series(recording.path, progress=lambda done, total: calls.append((done, total)))
    size = recording.path.stat().st_size
    assert len(calls) > 2 and calls[-1] == (size, size)
    assert [done for done, _ in calls] == sorted(done for done, _ in calls)


@pytest.fixture
def two_namespaces(tmp_path: Path) -> Path:
    path = tmp_path / 'two.mcap'
    with McapRecorder(path) as recorder:
        for namespace in ('/a', '/b'):
            recorder.add_channel(f'{namespace}/joint_states', 'sensor_msgs/msg/JointState')
            recorder.add_channel(f'{namespace}/input_angle', 'std_msgs/msg/Float64')
        recorder.add_channel('/b/status', 'diagnostic_msgs/msg/DiagnosticStatus')
        for index in range(10):
            for namespace, offset in (('/a', 0.0), ('/b', 100.0)):
                recorder.write(f'{namespace}/joint_states', joint_state_cdr(index),
                               log_time_ns(index))
                recorder.write(f'{namespace}/input_angle', float64_cdr(offset + index),
                               log_time_ns(index))
    return path


@pytest.mark.parametrize(('options', 'match'), [
    ({}, "topic 'joint_states' is ambiguous: /a/joint_states, /b/joint_states"),
    ({'joint_topic': '/a/joint_states'}, "'input_angle' is ambiguous"),
    ({'joint_topic': '/c/joint_states', 'input_topic': '/a/input_angle'},
     r"topic '/c/joint_states' not found; topics present: /a/input_angle "
     r'\(std_msgs/msg/Float64\), /a/joint_states \(sensor_msgs/msg/JointState\)'),
    ({'joint_topic': '/a/joint_states', 'input_topic': 'missing'},
     "topic 'missing' not found; topics present: .*/b/status"),
    ({'joint_topic': '/a/input_angle', 'input_topic': '/a/input_angle'},
     'topic /a/input_angle has type std_msgs/msg/Float64, expected sensor_msgs/msg/JointState'),
    ({'joint_topic': '/a/joint_states', 'input_topic': '/b/status'},
     'has type diagnostic_msgs/msg/DiagnosticStatus, expected std_msgs/msg/Float64'),
    ({'joint_topic': '/a/joint_states', 'input_topic': '/a/input_angle',
      'joint_names': ('motor', 'shaft')},
     r"/a/joint_states: no joint 'shaft' in JointState names \['motor', 'load'\]"),
])
def test_topic_errors(two_namespaces: Path, options: dict[str, object], match: str) -> None:
    with pytest.raises(RecordingError, match=match):
        read_series(two_namespaces, **options)  # type: ignore[arg-type]


@pytest.mark.parametrize(('joint', 'inputs', 'offset'), [
    ('/b/joint_states', '/b/input_angle', 100.0),
    ('b/joint_states', 'b/input_angle', 100.0),
    ('a/joint_states', '/a/input_angle', 0.0),
])
def test_explicit_topics(two_namespaces: Path, joint: str, inputs: str, offset: float) -> None:
    series = read_series(two_namespaces, joint_topic=joint, input_topic=inputs)
    np.testing.assert_array_equal(series.input_value, offset + np.arange(10.0))
    assert series.motor_topic == '/' + joint.lstrip('/')


def test_without_input_topic_the_input_is_empty(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / 'r.mcap') as recorder:
        recorder.add_channel('joint_states', 'sensor_msgs/msg/JointState')
        recorder.write('joint_states', joint_state_cdr(0), 5)
    series = read_series(tmp_path / 'r.mcap')
    assert series.input_topic is None and series.input_value.size == 0
    assert series.motor_angle.tolist() == [motor_angle(0)]


def test_separate_float64_topics(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / 'r.mcap') as recorder:
        recorder.add_channel('motor', 'std_msgs/msg/Float64')
        recorder.add_channel('load', 'std_msgs/msg/Float64')
        for index in range(20):
            recorder.write('motor', float64_cdr(motor_angle(index)), log_time_ns(index))
            if index < 19:
                recorder.write('load', float64_cdr(load_angle(index)), log_time_ns(index) + 7)
    series = read_series(tmp_path / 'r.mcap', motor_topic='motor', load_topic='load')
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(19)])
    np.testing.assert_array_equal(series.load_angle, [load_angle(i) for i in range(19)])
    assert np.isnan(series.sample_time).all() and series.motor_velocity is None
    with pytest.raises(ValueError, match='motor_topic and load_topic together'):
        read_series(tmp_path / 'r.mcap', motor_topic='motor')


def test_mixed_layouts_in_one_chunk(tmp_path: Path) -> None:
    """frame_id lengths, name order and a missing velocity array change the CDR layout."""
    def message(index: int) -> bytes:
        names = ('load', 'motor') if index % 3 == 0 else ('motor', 'extra', 'load')
        return joint_state_cdr(index, names=names, frame_id='f' * (index % 13),
                               velocity=index % 4 != 1)

    count = 120  # 13 * 2 * 2 > _MAX_LAYOUTS layouts: the one-by-one path is used too
    with McapRecorder(tmp_path / 'r.mcap') as recorder:
        recorder.add_channel('joint_states', 'sensor_msgs/msg/JointState')
        for index in range(count):
            recorder.write('joint_states', message(index), log_time_ns(index))
    series = read_series(tmp_path / 'r.mcap')
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(count)])
    np.testing.assert_array_equal(series.load_angle, [load_angle(i) for i in range(count)])
    assert series.motor_velocity is not None
    expected = [np.nan if i % 4 == 1 else motor_velocity(i) for i in range(count)]
    np.testing.assert_array_equal(series.motor_velocity, expected)


def test_rclpy_padding_after_the_last_field_is_ignored(tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    message = JointState(name=['motor', 'load'], position=[1.0, 2.0], velocity=[3.0, 4.0])
    data = bytes(serialize_message(message))  # empty effort: rclpy pads past the last field
    with McapRecorder(tmp_path / 'r.mcap') as recorder:
        recorder.add_channel('joint_states', 'sensor_msgs/msg/JointState')
        recorder.write('joint_states', data, 1)
    series = read_series(tmp_path / 'r.mcap')
    assert (series.motor_angle.tolist(), series.load_angle.tolist()) == ([1.0], [2.0])


def test_big_endian_cdr(tmp_path: Path, typestore: Typestore) -> None:
    joint_state = typestore.types['sensor_msgs/msg/JointState']
    header = typestore.types['std_msgs/msg/Header']
    time = typestore.types['builtin_interfaces/msg/Time']
    float64 = typestore.types['std_msgs/msg/Float64']
    with McapRecorder(tmp_path / 'r.mcap') as recorder:
        recorder.add_channel('joint_states', 'sensor_msgs/msg/JointState')
        recorder.add_channel('input_angle', 'std_msgs/msg/Float64')
        for index, little in enumerate((True, False, False, True)):
            message = joint_state(header=header(stamp=time(sec=index, nanosec=9), frame_id='x'),
                                  name=['motor', 'load'],
                                  position=np.array([motor_angle(index), load_angle(index)]),
                                  velocity=np.array([0.5, 0.25]), effort=np.array([]))
            recorder.write('joint_states', bytes(typestore.serialize_cdr(
                message, 'sensor_msgs/msg/JointState', little_endian=little)), index)
            recorder.write('input_angle', bytes(typestore.serialize_cdr(
                float64(data=input_value(index)), 'std_msgs/msg/Float64',
                little_endian=little)), index)
    series = read_series(tmp_path / 'r.mcap')
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(4)])
    np.testing.assert_array_equal(series.input_value, [input_value(i) for i in range(4)])
    np.testing.assert_array_equal(series.sample_time, np.arange(4.0))


@pytest.mark.parametrize('options', [
    {'use_chunking': False},
    {'index_types': IndexType.NONE},
    {'compression': CompressionType.NONE},
    {'compression': CompressionType.ZSTD},
])
def test_files_of_other_writers(tmp_path: Path, options: dict[str, object]) -> None:
    if options.get('compression') == CompressionType.ZSTD:
        pytest.importorskip('zstandard')
    path = tmp_path / 'other.mcap'
    with path.open('wb') as stream:
        writer = Writer(stream, chunk_size=3_000, **options)  # type: ignore[arg-type]
        writer.start(profile='ros2', library='test')
        definition = message_definition('sensor_msgs/msg/JointState')
        schema = writer.register_schema(definition.name, 'ros2msg', definition.text.encode())
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        for index in range(100):
            writer.add_message(channel, log_time_ns(index), joint_state_cdr(index),
                               log_time_ns(index))
        writer.finish()
    series = read_series(path)
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(100)])
    assert not series.truncated


def _stream_count(path: Path) -> int:
    """How many messages mcap's own streaming reader gets from a damaged file."""
    count = 0
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                count += isinstance(record, Message) and record.channel_id == 1
        except Exception:  # noqa: BLE001 - EndOfFile, or garbage it cannot parse
            pass
    return count


@pytest.mark.parametrize('keep', [0.25, 0.5, 0.75, 0.99, -37, -1])
def test_cut_files_give_the_readable_prefix(recording: Standard, tmp_path: Path,
                                            keep: float) -> None:
    data = recording.path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * keep)] if keep > 0 else data[:int(keep)])
    series = read_series(cut)
    assert series.truncated and series.problems
    count = series.motor_angle.size
    assert count == _stream_count(cut) > 0
    np.testing.assert_array_equal(series.motor_angle, _expected(count)['motor'])


@pytest.mark.parametrize(('content', 'match'), [
    (b'', 'bad.mcap is empty \\(0 bytes\\): not an MCAP recording$'),
    (b'\x89MCA', 'topics present: none \\(the file is truncated: cut short at byte 4'),
    (b'\x89MCAP0\r\n', 'topics present: none \\(the file is truncated: no footer'),
    (b'\x89MCAP0\r\n\x01\x10\x00',
     'topics present: none \\(the file is truncated: cut short at byte 11, inside the record '
     'at byte 8'),
    (b'hello, this is text\n', 'is not an MCAP file'),
    (bytes(range(256)) * 4, 'is not an MCAP file'),
])
def test_empty_and_foreign_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / 'bad.mcap'
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=match):
        read_series(path)


def test_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match='cannot open'):
        read_series(tmp_path / 'nothing.mcap')


def test_garbage_after_the_end(recording: Standard, tmp_path: Path) -> None:
    path = tmp_path / 'tail.mcap'
    path.write_bytes(recording.path.read_bytes() + b'\x00garbage' * 10)
    series = read_series(path)
    assert series.truncated and series.motor_angle.size == SAMPLES


def _chunks(path: Path) -> list[ChunkIndex]:
    with path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return list(summary.chunk_indexes)


def test_a_garbled_chunk_is_skipped(recording: Standard, tmp_path: Path) -> None:
    data = bytearray(recording.path.read_bytes())
    chunks = _chunks(recording.path)
    chunk = chunks[len(chunks) // 2]
    data_start = chunk.chunk_start_offset + chunk.chunk_length - chunk.compressed_size
    data[data_start + 10:data_start + 74] = bytes(64)  # inside its compressed data
    path = tmp_path / 'garbled.mcap'
    path.write_bytes(bytes(data))
    series = read_series(path)
    assert series.truncated
    assert any('unreadable' in p for p in series.problems)
    assert 0 < series.motor_angle.size < SAMPLES
    assert set(series.motor_angle.tolist()) <= set(_expected(SAMPLES)['motor'])


def _damage(data: bytearray, chunk: ChunkIndex, where: str) -> None:
    """Garble ``chunk``'s record length, or flip one byte of its compressed records."""
    if where == 'length':
        data[chunk.chunk_start_offset + 1:chunk.chunk_start_offset + 9] = b'\xff' * 8
    else:
        data[chunk.chunk_start_offset + chunk.chunk_length - chunk.compressed_size + 50] ^= 0xFF


@pytest.mark.parametrize('where', ['length', 'data'])
@pytest.mark.parametrize('which', ['first', 'middle'])
def test_a_damaged_chunk_of_a_finished_file_loses_only_its_messages(
        recording: Standard, tmp_path: Path, which: str, where: str) -> None:
    """The first chunk also holds the Schema and Channel records: the summary stands in."""
    data = bytearray(recording.path.read_bytes())
    chunks = sorted(_chunks(recording.path), key=lambda c: c.chunk_start_offset)
    chunk = chunks[0 if which == 'first' else len(chunks) // 2]
    _damage(data, chunk, where)
    path = tmp_path / 'damaged.mcap'
    path.write_bytes(bytes(data))
    series = read_series(path)
    kept = [i for i in range(SAMPLES)
            if not chunk.message_start_time <= log_time_ns(i) <= chunk.message_end_time]
    assert 0 < len(kept) < SAMPLES
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in kept])
    assert series.topics == (('/servo/input_angle', 'std_msgs/msg/Float64'),
                             ('/servo/joint_states', 'sensor_msgs/msg/JointState'))
    assert series.truncated and condition(series.problems) == 'damaged'
    assert f'at byte {chunk.chunk_start_offset}' in series.problems[0]


def test_garbage_in_a_record_header_of_a_killed_file_stops_the_scan(
        recording: Standard, tmp_path: Path) -> None:
    """Without a summary nothing tells where the next chunk starts: the readable prefix."""
    chunks = sorted(_chunks(recording.path), key=lambda c: c.chunk_start_offset)
    end = chunks[-1].chunk_start_offset + chunks[-1].chunk_length + (
        chunks[-1].message_index_length)
    data = bytearray(recording.path.read_bytes()[:end])  # no summary, no footer
    _damage(data, chunks[len(chunks) // 2], 'length')
    path = tmp_path / 'header.mcap'
    path.write_bytes(bytes(data))
    series = read_series(path)
    assert series.truncated
    count = series.motor_angle.size
    assert 0 < count < SAMPLES
    np.testing.assert_array_equal(series.motor_angle, _expected(count)['motor'])
    assert count == _stream_count(path)
