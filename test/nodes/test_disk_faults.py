"""Disk faults under the analysis node: a full disk (a small tmpfs) and a read-only output
directory give a clear error in the log and on /diagnostics, the node keeps analyzing and
publishing half cycles, and no unreadable partial file is left behind."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
from pathlib import Path
import subprocess
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from sensor_msgs.msg import JointState

from servo_backlash.cli.processes import NodeProcess, ros_environment
from servo_backlash.nodes.commander import Commander
from servo_backlash.recording.reader import read_series

pytestmark = pytest.mark.ros  # starts ROS participants (make test-fast leaves it out)

FAST_PLANT = ['-p', 'publish_clock:=true', '-p', 'time_scale:=10.0',
              '-p', 'publish_rate:=200.0', '-p', 'coulomb_friction:=0.0']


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


class Watcher:
    """Half cycles and analysis diagnostics seen by the commander's node."""

    def __init__(self, commander: Commander) -> None:
        self.commander = commander
        self.half_cycles: list[Any] = []
        self.diagnostics: list[dict[str, Any]] = []
        node = commander.node
        node.create_subscription(JointState, '/half_cycle', self.half_cycles.append, 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == '/servo_analysis: half cycles':  # its fully qualified name
                level = status.level
                level = int.from_bytes(level) if isinstance(level, bytes) else int(level)
                values = {item.key: item.value for item in status.values}
                self.diagnostics.append({'level': level, 'message': status.message, **values})

    def wait(self, predicate: Any, what: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                pytest.fail(f'timed out waiting for {what}')
            self.commander.spin_for(0.05)


def run_until_error(output_dir: Path, ros_domain_id: int, log_dir: Path) -> tuple[Any, str]:
    env = ros_environment(ros_domain_id)
    analysis_args = ['-p', 'use_sim_time:=true', '-p', f'output_dir:={output_dir}',
                     '-p', 'file_name:=run.mcap']
    with NodeProcess('plant', FAST_PLANT, env, str(log_dir / 'plant.log')), \
            NodeProcess('analysis', analysis_args, env, str(log_dir / 'analysis.log')) \
            as analysis, Commander(use_sim_time=True, domain_id=ros_domain_id) as commander:
        watcher = Watcher(commander)
        commander.wait_for_plant(60.0, also=('servo_analysis',))
        watcher.wait(lambda: any(d['level'] == 2 for d in watcher.diagnostics),
                     'an ERROR on /diagnostics')
        error = next(d for d in watcher.diagnostics if d['level'] == 2)
        assert analysis.running()
        # It keeps analyzing: a step still gives half cycles (C = 0 rings for long).
        commander.send(10.0)
        watcher.wait(lambda: len(watcher.half_cycles) >= 3, 'half cycles after the error')
        assert analysis.stop() == 0
    log = (log_dir / 'analysis.log').read_text()
    return error, log


def test_full_disk(tmp_path: Path, ros_domain_id: int) -> None:
    with tmpfs(tmp_path / 'small', 'size=192k') as small:
        error, log = run_until_error(small, ros_domain_id, tmp_path)
        assert 'No space left' in error['recording_error'] or 'ENOSPC' in error[
            'recording_error'], error
        assert 'recording stopped' in log
        files = list(small.iterdir())
        for path in files:  # whatever is left is readable
            series = read_series(path)
            assert series.motor_angle.size > 0


def test_read_only_output_directory(tmp_path: Path, ros_domain_id: int) -> None:
    with tmpfs(tmp_path / 'ro', 'ro,size=64k') as read_only:
        error, log = run_until_error(read_only, ros_domain_id, tmp_path)
        assert 'Read-only file system' in error['recording_error'], error
        assert 'cannot record' in log and 'analysis goes on' in log
        assert list(read_only.iterdir()) == []


def test_missing_output_directory_is_created(tmp_path: Path, ros_domain_id: int) -> None:
    target = tmp_path / 'a' / 'b'
    env = ros_environment(ros_domain_id)
    args = ['-p', f'output_dir:={target}', '-p', 'file_name:=x.mcap']
    with NodeProcess('analysis', args, env, str(tmp_path / 'analysis.log')) as analysis:
        end = time.monotonic() + 30.0
        while not (target / 'x.mcap').exists():
            assert time.monotonic() < end, (tmp_path / 'analysis.log').read_text()
            time.sleep(0.05)  # polling the file system, not synchronising with DDS
        assert analysis.stop() == 0
    from rosbags.highlevel import AnyReader

    with AnyReader([target / 'x.mcap']) as reader:  # a finished, valid file
        assert {c.topic for c in reader.connections} >= {'/diagnostics'}
