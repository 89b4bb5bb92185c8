"""A full or failing device: one RecordingError, and a file that stays readable."""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np
import pytest
from recording_samples import joint_state_cdr, log_time_ns, motor_angle, stream_messages
from rosbags.highlevel import AnyReader

from servo_backlash.recording import read_series
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.writer import McapRecorder


class Device:
    """A real file on a pretend device of ``capacity`` bytes.

    A write that does not fit writes what fits (a short write, as the kernel does); the next
    one raises ENOSPC. Truncating frees the space again, unless ``stuck``: then every write
    after the first failure fails. ``eio_on_flush`` makes the n-th flush() raise EIO.
    """

    def __init__(self, path: Path, capacity: int, *, stuck: bool = False,
                 eio_on_flush: int | None = None) -> None:
        self.file = open(path, 'xb', buffering=0)
        self.capacity, self.stuck, self.failed = capacity, stuck, False
        self.eio_on_flush, self.flushes = eio_on_flush, 0

    def write(self, data: bytes) -> int:
        free = self.capacity - self.file.tell()
        if (self.failed and self.stuck) or free <= 0:
            self.failed = True
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return int(self.file.write(memoryview(data)[:free]))

    def flush(self) -> None:
        self.flushes += 1
        if self.eio_on_flush is not None and self.flushes >= self.eio_on_flush:
            raise OSError(errno.EIO, os.strerror(errno.EIO))

    def fileno(self) -> int:
        return self.file.fileno()

    def truncate(self, size: int) -> int:
        return int(self.file.truncate(size))

    def seek(self, offset: int, whence: int = 0) -> int:
        return int(self.file.seek(offset, whence))

    def close(self) -> None:
        self.file.close()


def _record_until_failure(path: Path, **device: Any) -> tuple[McapRecorder, RecordingError]:
    # clock fixed: chunks close by size only, so where the device fills up is reproducible
    # (with the wall clock a flush interval could end a chunk just short of the capacity,
    # leaving no room for the closing tail).
    recorder = McapRecorder(path, chunk_size=4_000, clock=lambda: 0.0,
                            opener=lambda p: cast(BinaryIO, Device(p, **device)))
    recorder.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
    with pytest.raises(RecordingError) as caught:
        for index in range(100_000):
            recorder.write('/joint_states', joint_state_cdr(index), log_time_ns(index))
            if index % 50 == 49:
                recorder.flush()
    return recorder, caught.value


def _check_prefix(path: Path, recorder: McapRecorder) -> int:
    series = read_series(path)
    count = series.motor_angle.size
    assert recorder.messages_on_disk <= count <= recorder.messages_written
    np.testing.assert_array_equal(series.motor_angle, [motor_angle(i) for i in range(count)])
    return count


def test_enospc_closes_the_file_at_the_last_whole_chunk(tmp_path: Path) -> None:
    path = tmp_path / 'full.mcap'
    recorder, error = _record_until_failure(path, capacity=60_000)
    assert isinstance(error.__cause__, OSError) and error.__cause__.errno == errno.ENOSPC
    assert 'No space left on device' in str(error) and 'closed without a summary' in str(error)
    count = _check_prefix(path, recorder)
    assert count > 0 and path.stat().st_size <= 60_000
    with AnyReader([path]) as reader:  # a complete MCAP: rosbags opens it (scanning it)
        assert reader.message_count == count
    with pytest.raises(RecordingError, match='failed earlier'):
        recorder.write('/joint_states', joint_state_cdr(0), 0)
    assert recorder.finish() == [path]  # no second error; nothing more is written


def test_a_stuck_device_leaves_a_readable_prefix(tmp_path: Path) -> None:
    path = tmp_path / 'stuck.mcap'
    recorder, error = _record_until_failure(path, capacity=60_000, stuck=True)
    assert 'without a footer' in str(error)
    count = _check_prefix(path, recorder)
    assert read_series(path).truncated
    assert len(stream_messages(path)) == count


def test_eio_on_flush(tmp_path: Path) -> None:
    path = tmp_path / 'eio.mcap'
    recorder, error = _record_until_failure(path, capacity=10**9, eio_on_flush=3)
    assert isinstance(error.__cause__, OSError) and error.__cause__.errno == errno.EIO
    _check_prefix(path, recorder)


def test_a_device_full_from_the_start_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / 'none.mcap'
    with pytest.raises(RecordingError, match='no complete record and was deleted'):
        McapRecorder(path, opener=lambda p: cast(BinaryIO, Device(p, capacity=20)))
    assert not path.exists()


def test_enospc_while_writing_the_summary(tmp_path: Path) -> None:
    reference = tmp_path / 'reference.mcap'

    def fill(recorder: McapRecorder) -> None:
        recorder.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
        for index in range(200):
            recorder.write('/joint_states', joint_state_cdr(index), log_time_ns(index))

    # clock fixed in both: chunks close by size only, so the second file's summary starts
    # where the reference's does (a flush interval on the wall clock could move it)
    with McapRecorder(reference, clock=lambda: 0.0) as recorder:
        fill(recorder)
    data = reference.read_bytes()
    summary_start = int.from_bytes(data[-28:-20], 'little')
    assert len(data) - summary_start > 200  # the summary repeats the schema: it is large
    path = tmp_path / 'summary.mcap'
    recorder = McapRecorder(path, clock=lambda: 0.0, opener=lambda p: cast(
        BinaryIO, Device(p, capacity=summary_start + 100)))
    fill(recorder)
    with pytest.raises(RecordingError, match='closed without a summary'):
        recorder.finish()
    assert recorder.finish() == [path]
    with AnyReader([path]) as reader:
        assert reader.message_count == 200


def test_the_original_error_leaves_the_with_block(tmp_path: Path) -> None:
    path = tmp_path / 'with.mcap'
    opener = lambda p: cast(BinaryIO, Device(p, capacity=30_000, stuck=True))  # noqa: E731
    with pytest.raises(RecordingError, match='No space left'):
        with McapRecorder(path, chunk_size=2_000, opener=opener) as recorder:
            recorder.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
            for index in range(100_000):
                recorder.write('/joint_states', joint_state_cdr(index), log_time_ns(index))
    assert read_series(path).motor_angle.size > 0
