"""``servo-backlash recover IN OUT``: a cut recording made whole, judged by rosbags and mcap."""

from __future__ import annotations

import io
import json
from pathlib import Path
import struct

from analyze_samples import write_recording
from cli_run import run_cli
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader, NonSeekingReader
from mcap.records import ChunkIndex, Message
from mcap.stream_reader import StreamReader
import pytest
from rosbags.highlevel import AnyReader

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    return run_cli(capsys, ['recover', *argv])


def one_error_line(outcome: tuple[int, str, str]) -> str:
    code, out, err = outcome
    assert code == 2 and out == '' and err.count('\n') == 1, outcome
    assert err.startswith('servo-backlash: error: ')
    return err


def streamed_count(data: bytes) -> int:
    """Messages mcap's streaming reader gets from ``data`` before any damage."""
    count = 0
    try:
        for _ in NonSeekingReader(io.BytesIO(data)).iter_messages(log_time_order=False):
            count += 1
    except (McapError, EOFError, ValueError, struct.error):  # the cut tail
        pass
    return count


@pytest.fixture(scope='module')
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    result = simulate(PlantParams(4.0, 1.0, 2.5, 1.0), [0.0], [10.0], 6.0, 200.0)
    return write_recording(tmp_path_factory.mktemp('whole') / 'r.mcap', result,
                           chunk_size=4096)


@pytest.mark.parametrize('fraction', [0.5, 0.9, 1.0])
def test_recovered_file_reads_in_rosbags(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                         whole: Path, fraction: float) -> None:
    data = whole.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * fraction)])
    expected = streamed_count(cut.read_bytes())
    assert expected > 0
    code, out, err = run(capsys, cut, tmp_path / 'out.mcap', '--json')
    assert code == 0 and err == ''
    doc = json.loads(out)
    assert doc['messages'] == expected
    assert doc['source_complete'] is (fraction == 1.0)
    with AnyReader([tmp_path / 'out.mcap']) as reader:
        assert reader.message_count == expected
    assert cut.read_bytes() == data[:int(len(data) * fraction)]  # the source untouched
    code, out, _ = run(capsys, cut, tmp_path / 'again.mcap')
    assert code == 0 and out.startswith(f'{tmp_path / "again.mcap"}: {expected} messages')


def test_existing_output_is_one_line_and_untouched(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    target = tmp_path / 'out.mcap'
    target.write_bytes(b'keep me')
    err = one_error_line(run(capsys, whole, target))
    assert f'{target} exists; refusing to overwrite it' in err
    assert target.read_bytes() == b'keep me'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.mcap']


@pytest.mark.parametrize(('kind', 'match'), [
    ('text', 'is not an MCAP file'),
    ('empty', 'is empty (0 bytes)'),
    ('missing', 'no such file'),
    ('directory', 'is a directory'),
    ('device', 'is a character device, not a regular file'),
])
def test_bad_source_is_one_line_and_leaves_nothing(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str, match: str) -> None:
    source = {'device': Path('/dev/null')}.get(kind, tmp_path / 'in.mcap')
    if kind == 'text':
        source.write_text('t,motor\n0,0\n')
    elif kind == 'empty':
        source.write_bytes(b'')
    elif kind == 'directory':
        source.mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    err = one_error_line(run(capsys, source, tmp_path / 'out.mcap'))
    assert match in err and str(source) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_output_in_a_missing_directory_is_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    err = one_error_line(run(capsys, whole, tmp_path / 'no' / 'out.mcap'))
    assert 'is not a directory' in err and not (tmp_path / 'no').exists()


# --- with --json, every outcome is one JSON document ------------------------------------------
@pytest.mark.parametrize('case', ['existing', 'bad_source', 'missing_directory'])
def test_json_errors_print_one_json_document(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path, case: str) -> None:
    source, target = whole, tmp_path / 'out.mcap'
    if case == 'existing':
        target.write_bytes(b'keep me')
    elif case == 'bad_source':
        source = tmp_path / 'in.mcap'
        source.write_text('t,motor\n0,0\n')
    else:
        target = tmp_path / 'no' / 'out.mcap'
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run(capsys, source, target, '--json')
    assert code == 2 and err.count('\n') == 1 and err.startswith('servo-backlash: error: ')
    doc = json.loads(out)  # exactly one document
    assert doc == {'error': err.removeprefix('servo-backlash: error: ').rstrip('\n'),
                   'source': str(source), 'destination': str(target)}
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    if case == 'existing':
        assert target.read_bytes() == b'keep me'


def test_json_success_prints_one_json_document(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    target = tmp_path / 'out.mcap'
    code, out, err = run(capsys, whole, target, '--json')
    doc = json.loads(out)
    assert code == 0 and err == ''
    assert doc['destination'] == str(target) and doc['source_complete'] is True
    with AnyReader([target]) as reader:  # rosbags, the independent reader
        assert doc['messages'] == reader.message_count > 0


# --- damage inside: the summary stands in for the chunk that held the channels ----------------
# The analysis node's default record_topics (config/servo.yaml), with their types.
NODE_TOPICS = {
    '/servo/input_angle': 'std_msgs/msg/Float64',
    '/servo/joint_states': 'sensor_msgs/msg/JointState',
    '/servo/events': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/servo/plant_description': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/servo/half_cycle': 'sensor_msgs/msg/JointState',
    '/servo/decrement': 'std_msgs/msg/Float64',
    '/servo/half_period': 'std_msgs/msg/Float64',
    '/servo/predictions': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def node_recording(path: Path, seconds: float) -> Path:
    """A recording laid out as the analysis node writes it: its nine channels registered at
    start-up (so the first chunk holds every Schema and Channel record), chunks closed every
    flush_interval of the recorder's clock, the simulated run's samples and events."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from servo_backlash.nodes import messages
    from servo_backlash.recording.writer import McapRecorder

    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    result = simulate(params, [0.0], [10.0], seconds, 500.0)
    origin = 1_700_000_000_000_000_000
    now = [0.0]
    with McapRecorder(path, fsync=False, flush_interval=1.0,
                      clock=lambda: now[0]) as recorder:
        for topic, msgtype in NODE_TOPICS.items():
            recorder.add_channel(topic, msgtype)
        recorder.write('/servo/plant_description', bytes(serialize_message(
            messages.description_status(params, origin, 0))), origin)
        recorder.write('/servo/input_angle', bytes(serialize_message(Float64(data=10.0))),
                       origin + 1)
        events = iter(result.events)
        event = next(events, None)
        for k in range(result.t.size):
            now[0] = float(result.t[k])
            at = origin + int(round(now[0] * 1e9)) + 1000
            while event is not None and event.time <= now[0]:
                recorder.write('/servo/events', bytes(serialize_message(
                    messages.event_status(event, origin))), at - 500)
                event = next(events, None)
            state = JointState(name=['motor', 'load'],
                               position=[float(result.motor_angle[k]),
                                         float(result.load_angle[k])])
            state.header.stamp = messages.stamp(at - 1000)
            recorder.write('/servo/joint_states', bytes(serialize_message(state)), at)
            if k % 500 == 0:
                recorder.write('/diagnostics', bytes(serialize_message(DiagnosticArray())),
                               at + 1)
            recorder.flush_if_due()
    return path


@pytest.fixture(scope='module')
def node_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return node_recording(tmp_path_factory.mktemp('node') / 'servo.mcap', 6.0)


def messages_outside(path: Path, chunk: ChunkIndex) -> list[tuple[str, int, bytes]]:
    """(topic, log time, data) of every message of the intact ``path`` not in ``chunk``, read
    by mcap: the whole file through its summary, the chunk's own records by mcap's
    StreamReader (which breaks the chunk up)."""
    data = path.read_bytes()
    with path.open('rb') as stream:
        reader = make_reader(stream)
        every = [(channel.topic, message.log_time, message.data)
                 for _, channel, message in reader.iter_messages(log_time_order=False)]
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.id: c.topic for c in summary.channels.values()}
    inside = io.BytesIO(data[chunk.chunk_start_offset:
                             chunk.chunk_start_offset + chunk.chunk_length])
    lost = []
    try:
        for record in StreamReader(inside, skip_magic=True).records:
            if isinstance(record, Message):
                lost.append((channels[record.channel_id], record.log_time, record.data))
    except EndOfFile:  # the chunk alone: no record follows it
        pass
    assert lost and len(lost) < len(every)
    kept = list(every)
    for item in lost:
        kept.remove(item)
    return sorted(kept)


@pytest.mark.parametrize('where', ['a byte of its records', 'its length'])
def test_damage_in_the_first_chunk_keeps_every_channel_and_every_intact_message(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, node_file: Path,
        where: str) -> None:
    with node_file.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    first = chunks[0]
    assert len(chunks) >= 4 and first.chunk_start_offset < 1000 < (
        first.chunk_start_offset + first.chunk_length)
    data = bytearray(node_file.read_bytes())
    if where == 'its length':
        data[first.chunk_start_offset + 1:first.chunk_start_offset + 9] = b'\xff' * 8
    else:
        data[1000] ^= 0x01  # one flipped bit, inside the first chunk's compressed records
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    target = tmp_path / 'out.mcap'
    code, out, err = run(capsys, damaged, target)
    expected = messages_outside(node_file, first)
    assert code == 0 and err == '', (out, err)
    assert out.startswith(f'{target}: {len(expected)} messages on 9 topics copied from '
                          f'{damaged} (damaged: '), out
    assert f'at byte {first.chunk_start_offset}' in out and 'truncated' not in out
    with AnyReader([target]) as reader:  # rosbags judges the copy
        assert {c.topic: c.msgtype for c in reader.connections} == NODE_TOPICS
        copied = sorted((c.topic, stamp, bytes(raw))
                        for c, stamp, raw in reader.messages())
    assert copied == expected
    assert damaged.read_bytes() == bytes(data)  # the source untouched


@pytest.mark.parametrize('kind', ['damaged', 'no_messages'])
def test_a_copy_without_any_message_is_refused(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path, kind: str) -> None:
    """A recording whose only chunk is damaged, or one that holds no message at all."""
    from servo_backlash.recording.writer import McapRecorder

    source = tmp_path / 'in.mcap'
    if kind == 'damaged':
        node_recording(source, 0.5)
        with source.open('rb') as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None and len(summary.chunk_indexes) == 1
        data = bytearray(source.read_bytes())
        data[1000] ^= 0x01
        source.write_bytes(bytes(data))
        match = (f'{source}: no message could be read (the file is damaged: chunk at byte '
                 f'{summary.chunk_indexes[0].chunk_start_offset} unreadable')
    else:
        with McapRecorder(source, fsync=False) as recorder:
            recorder.add_channel('/servo/joint_states', 'sensor_msgs/msg/JointState')
        match = f'{source} holds no message; nothing written'
    before = sorted(tmp_path.iterdir())
    err = one_error_line(run(capsys, source, tmp_path / 'out.mcap'))
    assert err.startswith(f'servo-backlash: error: {match}'), err
    assert err.rstrip().endswith('nothing written')
    assert sorted(tmp_path.iterdir()) == before
