"""Flush interval, SIGKILL of a recording process, and recovery of what it left."""

from __future__ import annotations

import io
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
import numpy as np
import pytest
from recording_samples import (
    joint_state_cdr,
    load_angle,
    log_time_ns,
    motor_angle,
    stream_messages,
)
from rosbags.highlevel import AnyReader
from rosbags.highlevel.anyreader import AnyReaderError

from servo_backlash.recording import read_series, recover_file
from servo_backlash.recording.writer import McapRecorder

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_data_older_than_the_interval_is_on_disk(tmp_path: Path) -> None:
    clock = FakeClock()
    path = tmp_path / 'r.mcap'
    recorder = McapRecorder(path, flush_interval=1.0, clock=clock)
    recorder.add_channel('j', 'sensor_msgs/msg/JointState')
    for index in range(10):
        clock.now = 0.1 * index
        recorder.write('j', joint_state_cdr(index), log_time_ns(index))
    assert recorder.messages_on_disk == 0
    assert stream_messages(path) == []
    clock.now = 1.0
    recorder.write('j', joint_state_cdr(10), log_time_ns(10))
    assert recorder.messages_on_disk == recorder.messages_written == 11
    assert [m.sequence for m in stream_messages(path)] == list(range(11))
    recorder.write('j', joint_state_cdr(11), log_time_ns(11))
    assert not recorder.flush_if_due()  # interval not over
    clock.now = 2.5
    assert recorder.flush_if_due()
    assert not recorder.flush_if_due()  # nothing pending
    assert len(stream_messages(path)) == 12
    recorder.finish()
    assert not recorder.flush_if_due()


def test_background_flush_covers_idle_periods(tmp_path: Path) -> None:
    path = tmp_path / 'r.mcap'
    with McapRecorder(path, flush_interval=0.05, background_flush=True) as recorder:
        recorder.add_channel('j', 'sensor_msgs/msg/JointState')
        for index in range(5):
            recorder.write('j', joint_state_cdr(index), log_time_ns(index))
        deadline = time.monotonic() + 20.0
        while recorder.messages_on_disk < 5 and time.monotonic() < deadline:
            time.sleep(0.01)  # polling the condition, which the thread makes true
        assert recorder.messages_on_disk == 5
        assert len(stream_messages(path)) == 5
    with AnyReader([path]) as reader:
        assert reader.message_count == 5


CHILD = textwrap.dedent("""
    import sys
    sys.path[:0] = [{repo!r}, {here!r}]
    from recording_samples import joint_state_cdr, log_time_ns
    from servo_backlash.recording.writer import McapRecorder
    recorder = McapRecorder({path!r}, flush_interval=0.05)
    recorder.add_channel('/servo/joint_states', 'sensor_msgs/msg/JointState')
    recorder.add_metadata('servo_backlash', {{'run': 'killed'}})
    index, reported = 0, 0
    while True:
        recorder.write('/servo/joint_states', joint_state_cdr(index), log_time_ns(index))
        index += 1
        if recorder.messages_on_disk != reported:
            reported = recorder.messages_on_disk
            print(reported, flush=True)
""")


@pytest.fixture(scope='module')
def killed_recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A recording whose writer got SIGKILL after its third flush; (file, messages on disk)."""
    path = tmp_path_factory.mktemp('killed') / 'killed.mcap'
    script = CHILD.format(repo=str(REPO), here=str(HERE), path=str(path))
    child = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        reports = [int(child.stdout.readline()) for _ in range(3)]
        os.kill(child.pid, signal.SIGKILL)
        assert child.wait(timeout=60) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return path, reports[-1]


def test_everything_flushed_before_the_kill_is_readable(killed_recording: tuple[Path, int]
                                                        ) -> None:
    path, on_disk = killed_recording
    streamed = stream_messages(path)
    assert len(streamed) >= on_disk > 0
    assert [m.sequence for m in streamed] == list(range(len(streamed)))
    series = read_series(path)
    assert series.truncated
    count = series.motor_angle.size
    assert count == len(streamed)
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(count)])
    np.testing.assert_array_equal(series.load_angle, [load_angle(i) for i in range(count)])
    assert series.metadata['servo_backlash'] == {'run': 'killed'}


def test_mcap_non_seeking_reader_reads_it(killed_recording: tuple[Path, int]) -> None:
    path, on_disk = killed_recording

    class Pipe(io.BytesIO):  # not seekable: make_reader picks the NonSeekingReader
        def seekable(self) -> bool:
            return False

    count = 0
    try:
        reader = make_reader(Pipe(path.read_bytes()))
        for _, channel, _ in reader.iter_messages(log_time_order=False):  # file order: streams
            assert channel.topic == '/servo/joint_states'
            count += 1
    except EndOfFile:
        pass
    assert count >= on_disk


def test_recover_file_completes_it(killed_recording: tuple[Path, int], tmp_path: Path) -> None:
    path, on_disk = killed_recording
    with pytest.raises(AnyReaderError):  # rosbags needs the footer
        with AnyReader([path]):
            pass
    report = recover_file(path, tmp_path / 'recovered.mcap')
    assert report.messages >= on_disk and not report.source_complete
    assert report.topics == ('/servo/joint_states',)
    with AnyReader([tmp_path / 'recovered.mcap']) as reader:
        assert reader.message_count == report.messages
        positions = [reader.deserialize(d, c.msgtype).position[0]  # type: ignore[attr-defined]
                     for c, _, d in reader.messages()]
    np.testing.assert_array_equal(positions, [motor_angle(i) for i in range(report.messages)])
    recovered = read_series(tmp_path / 'recovered.mcap')
    assert not recovered.truncated
    assert recovered.metadata['servo_backlash'] == {'run': 'killed'}
    assert recovered.metadata['recovered_from']['complete'] == 'false'
    with pytest.raises(FileExistsError):
        recover_file(path, tmp_path / 'recovered.mcap')
