"""Disk faults under the analysis node: a full disk (a small tmpfs) and a read-only output
directory give a clear error in the log and on /diagnostics, the node keeps analyzing and
publishing half cycles, and no unreadable partial file is left behind."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
from pathlib import Path
import subprocess
import time
from typing import TYPE_CHECKING

from analysis_helpers import (
    ANALYSIS_STATUS,
    recording_args,
    running,
    StartAnalysis,
    values,
    Watcher,
)
from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from std_msgs.msg import Float64

from servo_backlash.recording.reader import read_series

if TYPE_CHECKING:
    from conftest import StartNode

pytestmark = pytest.mark.ros  # starts ROS participants (make test-fast leaves it out)

# 200 samples/s (sim time) fill the small disk sooner; C = 0 rings for long.
PLANT_ARGS = ['-p', 'publish_rate:=200.0', '-p', 'coulomb_friction:=0.0']


@contextlib.contextmanager
def tmpfs(path: Path, options: str) -> Iterator[Path]:
    path.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {mounted.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def first_error(watcher: Watcher) -> dict[str, str] | None:
    """The values of the analysis's first ERROR status on its diagnostics (None: none yet)."""
    for array in list(watcher.diagnostics):
        for status in array.status:
            if (status.name == watcher.name(ANALYSIS_STATUS)
                    and status.level == DiagnosticStatus.ERROR):
                return values(status)
    return None


def run_until_error(output_dir: Path, plant_node: StartNode, analysis_node: StartAnalysis,
                    watcher: Watcher) -> tuple[dict[str, str], str]:
    """Plant and recording analysis until the analysis reports an ERROR; it keeps analyzing
    (a step still gives half cycles) and exits cleanly. The error's values and its log."""
    with running(plant_node, analysis_node, watcher, PLANT_ARGS, recording_args(output_dir),
                 'events') as (_, analysis):
        watcher.wait_for(lambda: first_error(watcher) is not None, 'an ERROR on diagnostics',
                         60.0)
        error = first_error(watcher)
        watcher.input_pub.publish(Float64(data=10.0))
        watcher.wait_for(lambda: len(watcher.half_cycles) >= 3, 'half cycles after the error',
                         60.0)
    assert error is not None
    return error, analysis.output()


def test_full_disk(tmp_path: Path, plant_node: StartNode, analysis_node: StartAnalysis,
                   watcher: Watcher) -> None:
    with tmpfs(tmp_path / 'small', 'size=192k') as small:
        error, log = run_until_error(small, plant_node, analysis_node, watcher)
        assert 'No space left' in error['recording_error'] or 'ENOSPC' in error[
            'recording_error'], error
        assert 'recording stopped' in log
        files = list(small.iterdir())
        for path in files:  # whatever is left is readable
            series = read_series(path)
            assert series.motor_angle.size > 0


def test_read_only_output_directory(tmp_path: Path, plant_node: StartNode,
                                    analysis_node: StartAnalysis, watcher: Watcher) -> None:
    with tmpfs(tmp_path / 'ro', 'ro,size=64k') as read_only:
        error, log = run_until_error(read_only, plant_node, analysis_node, watcher)
        assert 'Read-only file system' in error['recording_error'], error
        assert 'cannot record' in log and 'analysis goes on' in log
        assert list(read_only.iterdir()) == []


def test_missing_output_directory_is_created(tmp_path: Path,
                                             analysis_node: StartAnalysis) -> None:
    target = tmp_path / 'a' / 'b'
    with analysis_node('-p', f'output_dir:={target}', '-p', 'file_name:=x.mcap') as analysis:
        end = time.monotonic() + 30.0
        while not (target / 'x.mcap').exists():
            assert time.monotonic() < end, analysis.output()
            time.sleep(0.05)  # polling the file system, not synchronising with DDS
    from rosbags.highlevel import AnyReader

    with AnyReader([target / 'x.mcap']) as reader:  # a finished, valid file
        assert {c.topic for c in reader.connections} >= {'/diagnostics'}
