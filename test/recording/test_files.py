"""Never overwrite, fresh names, output directories, rotation."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from mcap.reader import make_reader
import numpy as np
import pytest
from recording_samples import (
    float64_cdr,
    joint_state_cdr,
    log_time_ns,
    motor_angle,
    PERIOD_NS,
    Standard,
)
from rosbags.highlevel import AnyReader

from servo_backlash.recording import read_series, unique_path
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.writer import McapRecorder


def test_an_existing_file_is_never_overwritten(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    path.write_bytes(b'precious')
    with pytest.raises(FileExistsError, match='never overwritten'):
        McapRecorder(path)
    assert path.read_bytes() == b'precious'


def test_an_existing_rotated_sibling_blocks_rotation(tmp_path: Path) -> None:
    (tmp_path / 'run_0003.mcap').write_bytes(b'precious')
    with pytest.raises(FileExistsError, match='run_0003.mcap'):
        McapRecorder(tmp_path / 'run.mcap', max_seconds=10.0)
    assert not (tmp_path / 'run.mcap').exists()
    McapRecorder(tmp_path / 'run.mcap').finish()  # without rotation the sibling is no risk


def test_rotating_onto_a_file_made_meanwhile_fails_cleanly(tmp_path: Path) -> None:
    recorder = McapRecorder(tmp_path / 'run.mcap', max_seconds=1.0)
    recorder.add_channel('x', 'std_msgs/msg/Float64')
    recorder.write('x', float64_cdr(1.0), 0)
    (tmp_path / 'run_0001.mcap').write_bytes(b'precious')
    with pytest.raises(RecordingError, match='cannot rotate to .*run_0001.mcap'):
        recorder.write('x', float64_cdr(2.0), 2_000_000_000)
    assert (tmp_path / 'run_0001.mcap').read_bytes() == b'precious'
    with AnyReader([tmp_path / 'run.mcap']) as reader:
        assert reader.message_count == 1


def test_unique_path_skips_taken_names(tmp_path: Path) -> None:
    now = 1_700_000_000.0
    first = unique_path(tmp_path, 'servo', now=now)
    assert first.parent == tmp_path and first.suffix == '.mcap'
    assert first.name.startswith('servo_') and not first.exists()
    first.write_bytes(b'')
    second = unique_path(tmp_path, 'servo', now=now)
    assert second.name == first.stem + '-1.mcap'
    second.with_name(second.stem + '_0001.mcap').write_bytes(b'')  # a rotated sibling
    third = unique_path(tmp_path, 'servo', now=now)
    assert third.name == first.stem + '-2.mcap'
    McapRecorder(third).finish()
    with pytest.raises(ValueError, match='plain file name'):
        unique_path(tmp_path, 'a/b')


def test_the_output_directory_is_created(tmp_path: Path) -> None:
    path = tmp_path / 'deep' / 'er' / 'run.mcap'
    McapRecorder(path).finish()
    with AnyReader([path]) as reader:
        assert reader.message_count == 0


def test_a_file_in_place_of_the_directory_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / 'out').write_bytes(b'')
    with pytest.raises(RecordingError, match='cannot record into .*out: not a directory'):
        McapRecorder(tmp_path / 'out' / 'run.mcap')


def test_a_non_writable_directory_is_a_clear_error(tmp_path: Path) -> None:
    # Tests run as root, for whom chmod cannot forbid anything: the opener stands in for the
    # kernel's EACCES.
    def refuse(path: Path) -> BinaryIO:
        raise PermissionError(13, 'Permission denied', str(path))
    with pytest.raises(RecordingError, match='permission denied .*is .* writable'):
        McapRecorder(tmp_path / 'run.mcap', opener=refuse)


def _sequences(path: Path) -> list[int]:
    with path.open('rb') as stream:
        return [m.sequence for _, _, m in make_reader(stream).iter_messages()]


@pytest.mark.parametrize('limit', [{'max_seconds': 0.25}, {'max_bytes': 8_000}])
def test_rotation_writes_complete_files(
        tmp_path: Path, write_standard: Callable[..., Standard],
        limit: dict[str, float]) -> None:
    written = write_standard(tmp_path / 'run.mcap', 500, chunk_size=2_000, **limit)
    files = sorted(tmp_path.glob('run*.mcap'))
    assert files[0] == tmp_path / 'run.mcap'
    assert [f.name for f in files[1:]] == [f'run_{i:04d}.mcap' for i in range(1, len(files))]
    assert len(files) >= 3
    total, sequences = 0, []
    for path in files:
        with AnyReader([path]) as reader:  # each file has its own schemas and summary
            assert set(reader.topics) == {'/servo/joint_states', '/servo/input_angle'}
            total += reader.message_count
            if 'max_seconds' in limit:
                assert reader.duration <= limit['max_seconds'] * 1e9
        series = read_series(path)
        assert series.metadata['servo_backlash'] == {'velocity_constant': '4.0'}
        assert not series.truncated
        if 'max_bytes' in limit:
            summary_start = _summary_start(path)
            assert summary_start <= limit['max_bytes']
        sequences += _sequences(path)
    assert total == written.samples + written.inputs
    # each channel counts its messages from 0, continuing across the files
    assert sorted(sequences) == sorted([*range(written.samples), *range(written.inputs)])
    motor = np.concatenate([read_series(path).motor_angle for path in files])
    np.testing.assert_array_equal(motor, [motor_angle(i) for i in range(written.samples)])


def _summary_start(path: Path) -> int:
    data = path.read_bytes()
    return int.from_bytes(data[-37 + 9:-37 + 17], 'little')


def test_recorder_lists_the_files_it_wrote(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / 'r.mcap', max_seconds=0.01) as recorder:
        recorder.add_channel('j', 'sensor_msgs/msg/JointState')
        for index in range(20):
            recorder.write('j', joint_state_cdr(index), log_time_ns(index))
    per_file = 0.01e9 / PERIOD_NS
    assert len(recorder.files) == int(np.ceil(20 / per_file))
    assert recorder.files == sorted(tmp_path.glob('r*.mcap'))
