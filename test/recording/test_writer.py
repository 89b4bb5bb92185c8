"""McapRecorder round trips, judged by rosbags, mcap and mcap_ros2 (and our reader)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rclpy.serialization import serialize_message
from recording_samples import (
    float64_cdr,
    input_value,
    joint_state_cdr,
    load_angle,
    log_time_ns,
    mcap_ros2_messages,
    motor_angle,
    motor_velocity,
    Standard,
)
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys.store import Typestore

from servo_backlash import __version__
from servo_backlash.recording import qos_yaml_from_rclpy, read_series
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.qos import parse_qos_yaml, qos_profile_yaml
from servo_backlash.recording.schemas import message_definition
from servo_backlash.recording.writer import McapRecorder


def _diagnostics_cdr(index: int) -> bytes:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='servo', message=f'n{index}',
                              values=[KeyValue(key='decrement', value=str(0.5 * index))])
    return bytes(serialize_message(DiagnosticArray(status=[status])))


def _event_cdr(index: int) -> bytes:
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    return bytes(serialize_message(DiagnosticStatus(
        name='motor_stop', hardware_id='servo_plant',
        values=[KeyValue(key='time', value=str(index))])))


def _clock_cdr(index: int) -> bytes:
    from rosgraph_msgs.msg import Clock
    message = Clock()
    message.clock.sec = index
    return bytes(serialize_message(message))


def _multi_array_cdr(index: int) -> bytes:
    from std_msgs.msg import Float64MultiArray
    return bytes(serialize_message(Float64MultiArray(data=[float(index), 2.0 * index])))


def _rosbags_joint_cdr(typestore: Typestore, index: int) -> bytes:
    joint_state = typestore.types['sensor_msgs/msg/JointState']
    header = typestore.types['std_msgs/msg/Header']
    time = typestore.types['builtin_interfaces/msg/Time']
    message = joint_state(header=header(stamp=time(sec=index, nanosec=5), frame_id=''),
                          name=['motor', 'load'],
                          position=np.array([motor_angle(index), load_angle(index)]),
                          velocity=np.array([]), effort=np.array([]))
    return bytes(typestore.serialize_cdr(message, 'sensor_msgs/msg/JointState'))


TOPICS: dict[str, tuple[str, Callable[[int], bytes]]] = {
    '/servo/joint_states': ('sensor_msgs/msg/JointState', joint_state_cdr),
    '/servo/input_angle': ('std_msgs/msg/Float64', lambda i: float64_cdr(input_value(i))),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', _diagnostics_cdr),
    '/servo/events': ('diagnostic_msgs/msg/DiagnosticStatus', _event_cdr),
    '/clock': ('rosgraph_msgs/msg/Clock', _clock_cdr),
    '/servo/half_cycle_values': ('std_msgs/msg/Float64MultiArray', _multi_array_cdr),
}
COUNTS = {'/servo/joint_states': 300, '/servo/input_angle': 60, '/diagnostics': 7,
          '/servo/events': 11, '/clock': 30, '/servo/half_cycle_values': 5}
QOS = qos_yaml_from_rclpy(qos_profile_sensor_data)


@pytest.fixture
def mixed(tmp_path: Path) -> tuple[Path, dict[str, list[bytes]]]:
    """Every topic type we use, rclpy-serialized, interleaved in time order."""
    path = tmp_path / 'mixed.mcap'
    written: dict[str, list[bytes]] = {topic: [] for topic in TOPICS}
    schedule = sorted((index * 1_000_000_000 // count, topic, index)
                      for topic, count in COUNTS.items() for index in range(count))
    with McapRecorder(path, chunk_size=16 * 1024) as recorder:
        for topic, (msgtype, _) in TOPICS.items():
            recorder.add_channel(topic, msgtype, QOS if topic.endswith('joint_states') else None)
        recorder.add_metadata('servo_backlash',
                              {'version': __version__, 'coulomb_friction': '0.2'})
        for offset, topic, index in schedule:
            data = TOPICS[topic][1](index)
            recorder.write(topic, data, log_time_ns(0) + offset)
            written[topic].append(data)
    return path, written


def test_rosbags_reads_every_topic_and_message(mixed: tuple[Path, dict[str, list[bytes]]]
                                               ) -> None:
    path, written = mixed
    with AnyReader([path]) as reader:
        assert {t: i.msgcount for t, i in reader.topics.items()} == COUNTS
        assert {t: i.msgtype for t, i in reader.topics.items()} == {
            t: m for t, (m, _) in TOPICS.items()}
        raw: dict[str, list[bytes]] = {topic: [] for topic in TOPICS}
        for connection, _, data in reader.messages():
            raw[connection.topic].append(bytes(data))
            reader.deserialize(data, connection.msgtype)  # every schema decodes
        joint = next(c for c in reader.connections if c.topic == '/servo/joint_states')
        ext: Any = joint.ext  # rosbag2's connection extension
        qos = ext.offered_qos_profiles[0]
        assert qos.reliability == QosReliability.BEST_EFFORT
        assert qos.durability == QosDurability.VOLATILE
        assert qos.depth == 5
    assert raw == written  # the CDR bytes are stored unchanged


def test_rosbags_decodes_the_values(mixed: tuple[Path, dict[str, list[bytes]]]) -> None:
    path, _ = mixed
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == '/servo/joint_states']
        positions = [reader.deserialize(d, c.msgtype).position  # type: ignore[attr-defined]
                     for c, _, d in reader.messages(connections=connections)]
    expected = [[motor_angle(i), load_angle(i)] for i in range(COUNTS['/servo/joint_states'])]
    np.testing.assert_array_equal(np.array(positions), np.array(expected))


def test_mcap_ros2_reads_everything(mixed: tuple[Path, dict[str, list[bytes]]]) -> None:
    path, _ = mixed
    messages, counts = mcap_ros2_messages(path)
    assert counts == COUNTS
    events = [m.ros_msg for m in messages if m.channel.topic == '/servo/events']
    assert [e.values[0].value for e in events] == [str(i) for i in range(11)]


def test_mcap_file_structure(mixed: tuple[Path, dict[str, list[bytes]]]) -> None:
    path, _ = mixed
    with path.open('rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        assert header.profile == 'ros2'
        assert header.library.startswith(f'servo_backlash {__version__}')
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(COUNTS.values())
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
        assert {c.compression for c in summary.chunk_indexes} == {'lz4'}
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(schema.name).text
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            parse_qos_yaml(channel.metadata['offered_qos_profiles'])
        sequences: dict[int, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            sequences.setdefault(channel.id, []).append(message.sequence)
            assert message.publish_time == message.log_time
        assert all(s == list(range(len(s))) for s in sequences.values())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata == {'servo_backlash': {'version': __version__, 'coulomb_friction': '0.2'}}


def test_our_reader_agrees(mixed: tuple[Path, dict[str, list[bytes]]]) -> None:
    path, _ = mixed
    series = read_series(path)
    count = COUNTS['/servo/joint_states']
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(count)])
    np.testing.assert_array_equal(series.load_angle, [load_angle(i) for i in range(count)])
    assert series.motor_velocity is not None
    np.testing.assert_array_equal(series.motor_velocity,
                                  [motor_velocity(i) for i in range(count)])
    np.testing.assert_array_equal(series.input_value,
                                  [input_value(i) for i in range(COUNTS['/servo/input_angle'])])
    assert dict(series.message_counts) == COUNTS
    assert series.metadata['servo_backlash']['coulomb_friction'] == '0.2'
    assert not series.truncated


def test_rosbags_serialized_bytes_round_trip(tmp_path: Path, typestore: Typestore) -> None:
    path = tmp_path / 'rosbags.mcap'
    with McapRecorder(path) as recorder:
        recorder.add_channel('joint_states', 'sensor_msgs/msg/JointState')
        for index in range(50):
            recorder.write('joint_states', _rosbags_joint_cdr(typestore, index),
                           log_time_ns(index))
    series = read_series(path)
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(50)])
    np.testing.assert_array_equal(series.sample_time, np.arange(50.0))
    assert series.motor_velocity is None
    with AnyReader([path]) as reader:
        assert reader.message_count == 50


def test_publish_time_and_an_empty_recording(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / 'one.mcap') as recorder:
        recorder.add_channel('x', 'std_msgs/msg/Float64')
        recorder.write('x', float64_cdr(1.0), 2_000, publish_time_ns=1_000)
    with (tmp_path / 'one.mcap').open('rb') as stream:
        (_, _, message), = make_reader(stream).iter_messages()
    assert (message.log_time, message.publish_time) == (2_000, 1_000)
    with McapRecorder(tmp_path / 'empty.mcap') as recorder:
        recorder.add_channel('x', 'std_msgs/msg/Float64')
    with AnyReader([tmp_path / 'empty.mcap']) as reader:
        assert reader.message_count == 0
        assert list(reader.topics) == ['x']


def test_finish_is_idempotent_and_closes_the_recorder(tmp_path: Path) -> None:
    recorder = McapRecorder(tmp_path / 'r.mcap')
    recorder.add_channel('x', 'std_msgs/msg/Float64')
    recorder.write('x', float64_cdr(1.0), 5)
    assert recorder.finish() == [tmp_path / 'r.mcap']
    size = (tmp_path / 'r.mcap').stat().st_size
    assert recorder.finish() == [tmp_path / 'r.mcap']
    assert (tmp_path / 'r.mcap').stat().st_size == size
    with pytest.raises(RecordingError, match='is finished'):
        recorder.write('x', float64_cdr(2.0), 6)


@pytest.mark.parametrize(('call', 'error', 'match'), [
    (lambda r: r.write('nope', float64_cdr(1.0), 1), RecordingError, 'unknown topic nope'),
    (lambda r: r.write('x', 'text', 1), TypeError, 'cdr_bytes must be bytes'),
    (lambda r: r.write('x', b'\x01\x02', 1), RecordingError, 'not CDR data'),
    (lambda r: r.write('x', float64_cdr(1.0), -1), ValueError, 'uint64'),
    (lambda r: r.add_channel('x', 'std_msgs/msg/String'), RecordingError,
     'already recorded as std_msgs/msg/Float64'),
    (lambda r: r.add_channel('y', 'std_msgs/msg/Nope'), RecordingError,
     'no message definition'),
    (lambda r: r.add_channel('y', 'std_msgs/msg/String', 'history: [1'), ValueError,
     'not YAML'),
    (lambda r: r.add_channel('', 'std_msgs/msg/String'), ValueError, 'non-empty'),
    (lambda r: r.add_metadata('m', {'k': 1}), TypeError, 'str keys and values'),
])
def test_bad_calls_raise_and_leave_the_recording_intact(
        tmp_path: Path, call: Callable[[McapRecorder], Any], error: type[Exception],
        match: str) -> None:
    path = tmp_path / 'r.mcap'
    with McapRecorder(path) as recorder:
        recorder.add_channel('x', 'std_msgs/msg/Float64')
        with pytest.raises(error, match=match):
            call(recorder)
        assert recorder.add_channel('x', 'std_msgs/msg/Float64') == 1
        recorder.write('x', float64_cdr(3.0), 10)
    with AnyReader([path]) as reader:
        assert reader.message_count == 1


def test_qos_yaml_helpers() -> None:
    profile = QoSProfile(depth=7)
    yaml_text = qos_yaml_from_rclpy(profile, qos_profile_sensor_data)
    first, second = parse_qos_yaml(yaml_text)
    assert (first['reliability'], first['durability'], first['depth']) == (
        'reliable', 'volatile', 7)
    assert second['reliability'] == 'best_effort'
    assert first['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert parse_qos_yaml(qos_profile_yaml(durability='transient_local', depth=1))[0][
        'durability'] == 'transient_local'
    with pytest.raises(ValueError, match='reliability must be one of'):
        qos_profile_yaml(reliability='sometimes')
    with pytest.raises(ValueError, match='lacks depth'):
        parse_qos_yaml('- history: keep_last\n')


def test_standard_fixture_is_readable(tmp_path: Path,
                                      write_standard: Callable[..., Standard]) -> None:
    written = write_standard(tmp_path / 'std.mcap', 100)
    with AnyReader([written.path]) as reader:
        assert reader.message_count == written.samples + written.inputs


def test_rosbags_takes_the_file_itself_not_a_bare_directory(tmp_path: Path) -> None:
    """A single .mcap is a rosbag2 storage file for rosbags; a directory needs metadata.yaml.

    (ros2 bag info/play on Jazzy likewise open the file directly; a bag directory of our
    rotated files would need ``ros2 bag reindex`` to write its metadata.yaml.)
    """
    from rosbags.rosbag2 import Reader
    folder = tmp_path / 'bag'
    with McapRecorder(folder / 'bag_0.mcap') as recorder:
        recorder.add_channel('x', 'std_msgs/msg/Float64')
        recorder.write('x', float64_cdr(1.0), 1)
    with Reader(folder / 'bag_0.mcap') as reader:
        assert reader.message_count == 1
        assert [c.msgtype for c in reader.connections] == ['std_msgs/msg/Float64']
    with pytest.raises(FileNotFoundError, match='Expected metadata file'):
        Reader(folder)


@pytest.mark.parametrize(('messages', 'rotate'), [(0, False), (3, False), (400, True)])
def test_discard_deletes_the_recorders_own_files_and_nothing_else(
        tmp_path: Path, messages: int, rotate: bool) -> None:
    neighbour = tmp_path / 'other.mcap'
    neighbour.write_bytes(b'not ours')
    recorder = McapRecorder(tmp_path / 'run.mcap', background_flush=True,
                            max_bytes=1024 if rotate else None, fsync=False)
    recorder.add_channel('/input_angle', 'std_msgs/msg/Float64')
    for index in range(messages):
        recorder.write('/input_angle', float64_cdr(float(index)), log_time_ns(index))
    recorder.flush()
    created = recorder.files
    assert (len(created) > 1) is rotate and all(path.exists() for path in created)
    recorder.discard()
    recorder.discard()  # idempotent
    assert sorted(p.name for p in tmp_path.iterdir()) == ['other.mcap']
    assert neighbour.read_bytes() == b'not ours' and recorder.files == []
    with pytest.raises(RecordingError, match='is finished'):
        recorder.write('/input_angle', float64_cdr(1.0), log_time_ns(1))
