"""mcap_scan.scan and read_events: the one read path, judged by mcap's own readers.

The message stream ``scan`` delivers is compared with the Message records mcap's
``StreamReader`` yields (every writer option, cut files); the Message record layout it
exports with a record built by mcap's writer; ``read_events`` with the simulation that
produced the file and with mcap_ros2's decoding.
"""

from __future__ import annotations

from pathlib import Path
import struct

from analyze_samples import T0_NS, write_recording
from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, MCAP0_MAGIC, Writer
import numpy as np
from numpy.typing import NDArray
import pytest
from recording_samples import joint_state_cdr, log_time_ns, mcap_ros2_messages, stream_messages

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate, SimulationResult
from servo_backlash.recording.cdr import record_fields
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.events import read_events
from servo_backlash.recording.mcap_scan import (
    ChannelInfo,
    LOG_TIME_AT,
    MAGIC,
    MESSAGE_HEADER,
    PUBLISH_TIME_AT,
    scan,
    SEQUENCE_AT,
)
from servo_backlash.recording.schemas import message_definition

Seen = list[tuple[int, int, int, int, bytes]]  # channel, sequence, log, publish, data


@pytest.mark.parametrize(('channel', 'sequence', 'log_ns', 'publish_ns', 'data'), [
    (1, 0, 0, 0, b''),
    (7, 2**32 - 1, 2**63 - 1, 1, b'\x00\x01\x00\x00' + bytes(8)),  # int64 ns: < 2262
    (65535, 12345, T0_NS, T0_NS + 999, bytes(range(200))),
])
def test_the_message_record_layout_is_mcaps(channel: int, sequence: int, log_ns: int,
                                            publish_ns: int, data: bytes) -> None:
    builder = RecordBuilder()
    Message(channel, log_ns, data, publish_ns, sequence).write(builder)
    record = bytes(builder.end())
    assert MAGIC == MCAP0_MAGIC
    assert len(record) == MESSAGE_HEADER + len(data)
    assert struct.unpack_from('<I', record, SEQUENCE_AT)[0] == sequence
    assert struct.unpack_from('<Q', record, LOG_TIME_AT)[0] == log_ns
    assert struct.unpack_from('<Q', record, PUBLISH_TIME_AT)[0] == publish_ns
    buffer = np.frombuffer(record, dtype=np.uint8)
    times, starts, sizes = record_fields(buffer, np.zeros(1, dtype=np.int64))
    assert (int(times[0]), int(starts[0]), int(sizes[0])) == (log_ns, MESSAGE_HEADER,
                                                              len(data))


def _write(path: Path, options: dict[str, object], count: int = 300) -> None:
    with path.open('wb') as stream:
        writer = Writer(stream, chunk_size=2_000, **options)  # type: ignore[arg-type]
        writer.start(profile='ros2', library='test')
        definition = message_definition('sensor_msgs/msg/JointState')
        schema = writer.register_schema(definition.name, 'ros2msg', definition.text.encode())
        channels = [writer.register_channel(topic, 'cdr', schema) for topic in ('a', 'b')]
        writer.add_metadata('servo_backlash', {'velocity_constant': '4.0'})
        for index in range(count):
            writer.add_message(channels[index % 3 == 0], log_time_ns(index),
                               joint_state_cdr(index), log_time_ns(index) + 5, sequence=index)
        writer.finish()


def _scanned(path: Path) -> tuple[Seen, bool, dict[str, dict[str, str]]]:
    seen: Seen = []

    def sink(info: ChannelInfo, buffer: NDArray[np.uint8], offsets: NDArray[np.int64]
             ) -> None:
        raw = buffer.tobytes()
        for at in offsets.tolist():  # the MCAP spec's Message layout, written out here
            length, channel, sequence, log_ns, publish_ns = struct.unpack_from(
                '<QHIQQ', raw, at + 1)
            assert channel == info.channel_id
            seen.append((channel, sequence, log_ns, publish_ns, raw[at + 31:at + 9 + length]))

    result = scan(path, sink)
    return sorted(seen, key=lambda item: item[1]), result.complete, result.metadata


def _reference(path: Path) -> Seen:
    return sorted(((m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                   for m in stream_messages(path)), key=lambda item: item[1])


@pytest.mark.parametrize('options', [
    {},
    {'use_chunking': False},
    {'index_types': IndexType.NONE},
    {'compression': CompressionType.NONE},
    {'compression': CompressionType.ZSTD},
])
@pytest.mark.parametrize('keep', [1.0, 0.6, 0.3])
def test_scan_delivers_what_mcaps_stream_reader_yields(
        tmp_path: Path, options: dict[str, object], keep: float) -> None:
    whole = tmp_path / 'whole.mcap'
    _write(whole, options)
    data = whole.read_bytes()
    path = tmp_path / 'r.mcap'
    path.write_bytes(data[:int(len(data) * keep)])
    seen, complete, metadata = _scanned(path)
    expected = _reference(path)
    assert seen == expected and len(expected) > 0
    assert complete == (keep == 1.0)
    if keep == 1.0:
        assert len(seen) == 300
        assert metadata == {'servo_backlash': {'velocity_constant': '4.0'}}


@pytest.fixture(scope='module')
def run() -> SimulationResult:
    return simulate(PlantParams(10.0, 1.0, 0.0, 1.0), [0.0], [10.0], 6.0, 100.0)  # a limit cycle


@pytest.mark.parametrize('chunk_size', [1 << 20, 2_000])
def test_read_events_gives_the_runs_events(tmp_path: Path, run: SimulationResult,
                                           chunk_size: int) -> None:
    path = write_recording(tmp_path / 'r.mcap', run, lead_s=0.5, chunk_size=chunk_size)
    recorded = read_events(path, '/servo/events', '/servo/plant_description')
    assert not recorded.truncated
    assert [(e.kind, e.time) for _, e in recorded.events] == [
        (e.kind, e.time) for e in run.events]
    assert [d.time_origin_ns for _, d in recorded.descriptions] == [T0_NS + 500_000_000]
    assert recorded.descriptions[0][1].params == run.params
    decoded, _ = mcap_ros2_messages(path)
    names = [m.ros_msg.name for m in decoded if m.channel.topic == '/servo/events']
    assert [e.kind.value for _, e in recorded.events] == names
    assert [log for log, _ in recorded.events] == [
        m.log_time_ns for m in decoded if m.channel.topic == '/servo/events']


@pytest.mark.parametrize('keep', [0.3, 0.6])
def test_read_events_of_a_cut_file(tmp_path: Path, run: SimulationResult, keep: float) -> None:
    whole = write_recording(tmp_path / 'w.mcap', run, lead_s=0.5, chunk_size=2_000)
    data = whole.read_bytes()
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[:int(len(data) * keep)])
    recorded = read_events(path, '/servo/events', None)
    assert recorded.truncated and recorded.descriptions == ()
    count = len(_events_in(path))
    assert 0 < len(recorded.events) == count < len(run.events)
    assert [e.time for _, e in recorded.events] == [e.time for e in run.events[:count]]


def _events_in(path: Path) -> list[Message]:
    """The events messages mcap's StreamReader yields before the cut."""
    ids: set[int] = set()
    found: list[Message] = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel) and record.topic == '/servo/events':
                    ids.add(record.id)
                elif isinstance(record, Message) and record.channel_id in ids:
                    found.append(record)
        except Exception:  # noqa: BLE001 - the cut ends the stream
            pass
    return found


def test_read_events_of_a_file_that_is_not_mcap(tmp_path: Path) -> None:
    path = tmp_path / 'x.mcap'
    path.write_bytes(b'not an mcap file at all')
    with pytest.raises(RecordingError, match='is not an MCAP file'):
        read_events(path, 'events', None)


@pytest.mark.parametrize('which', [0, 3, -2])
def test_a_file_ending_at_a_flush_says_only_that_it_is_unfinished(tmp_path: Path,
                                                                  which: int) -> None:
    whole = tmp_path / 'whole.mcap'
    _write(whole, {})
    with whole.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[which]
    path = tmp_path / 'killed.mcap'
    path.write_bytes(whole.read_bytes()[:chunk.chunk_start_offset + chunk.chunk_length
                                        + chunk.message_index_length])
    assert scan(path, lambda *_: None).problems == [
        'no footer: the recording was not finished (killed or cut)']
    seen, complete, _ = _scanned(path)
    assert not complete and seen == _reference(path) and len(seen) > 0
